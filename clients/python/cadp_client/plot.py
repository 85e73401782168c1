"""Plots with matplotlib (PNG and GIF): watch a recorded battle as in the paper's figures.

>>> frames = envs.frames()                        # an environment created with record_frames
>>> render_episode(frames, "battle.gif")
"""
import math
from typing import List, Optional, Sequence

from cadp_client import football

TEAM_COLORS = ("tab:blue", "tab:red")  # combat: allies, enemies; football: left, right
PITCH_COLOR, LINE_COLOR, NET_COLOR = "#3a8c3a", "white", "0.85"
_MARKERS = {"marine": "o", "marauder": "s", "medivac": "P", "stalker": "D", "zealot": "^",
            "colossus": "X", "hydralisk": "v", "zergling": ".", "baneling": "*",
            "spine_crawler": "h"}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def render_episode(frames: Sequence[dict], path: str, fps: int = 4, title: Optional[str] = None,
                   dpi: int = 80) -> str:
    """Writes an animated GIF of recorded frames. Combat frames: units (blue allies, red enemies;
    marker by unit type), health bars (shields on top, in cyan) and attack/heal lines to the
    current target. Football frames (those with a ball, football.is_football_frame): the pitch
    with its lines, goals and penalty boxes, the left team in blue and the right in red (keepers
    as squares, agents ringed in white with their index), the ball on top.

    `frames` are dicts as returned by Environments.frames() (or frame messages converted with
    cadp_client.types.frame_to_dict). Returns `path`.
    """
    if not frames:
        raise ValueError("no frames to render (create the environments with record_frames=True)")
    plt = _pyplot()
    from matplotlib import animation

    if football.is_football_frame(frames[0]):
        fig, ax = plt.subplots(figsize=(8, 5.6))
        fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.93)

        def draw_frame(frame):
            _draw_football(ax, frame, title)
    else:
        fig, ax = plt.subplots(figsize=(6, 6))
        draw_frame = _combat_drawer(ax, frames, title)

    def draw(i):
        ax.clear()
        draw_frame(frames[i])
        return []

    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    anim.save(path, writer=animation.PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path


def _combat_drawer(ax, frames: Sequence[dict], title: Optional[str]):
    """draw(frame) for combat frames, in one square view around everything that moves in the
    episode (at least 10 map units across)."""
    xs = [u["x"] for f in frames for u in f["units"]]
    ys = [u["y"] for f in frames for u in f["units"]]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 8.0) + 4.0
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    x0, x1 = cx - span / 2, cx + span / 2
    y0, y1 = cy - span / 2, cy + span / 2

    def draw(frame):
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        units = frame["units"]
        for u in units:
            if not u["alive"]:
                ax.plot(u["x"], u["y"], "x", color="0.6", markersize=6)
                continue
            target = u.get("target", -1)
            if 0 <= target < len(units):
                t = units[target]
                ax.plot([u["x"], t["x"]], [u["y"], t["y"]], "-", lw=0.8, alpha=0.6,
                        color="tab:green" if t["team"] == u["team"] else TEAM_COLORS[u["team"]])
        for u in units:
            if not u["alive"]:
                continue
            color = TEAM_COLORS[u["team"]]
            ax.plot(u["x"], u["y"], _MARKERS.get(u["unit_type"], "o"), color=color, markersize=9)
            bar = 0.9
            frac = u["health"] / u["health_max"] if u["health_max"] else 0.0
            ax.plot([u["x"] - bar / 2, u["x"] - bar / 2 + bar * frac], [u["y"] + 0.6] * 2, "-",
                    color="tab:green", lw=2)
            if u.get("shield_max"):
                sfrac = u["shield"] / u["shield_max"]
                ax.plot([u["x"] - bar / 2, u["x"] - bar / 2 + bar * sfrac], [u["y"] + 0.8] * 2,
                        "-", color="tab:cyan", lw=2)
        alive = [sum(1 for u in units if u["alive"] and u["team"] == t) for t in (0, 1)]
        ax.set_title("%sstep %d   allies %d  enemies %d" % (
            (title + "   ") if title else "", frame["episode_step"], alive[0], alive[1]))

    return draw


def _draw_football(ax, frame: dict, title: Optional[str]) -> None:
    """One football frame on `ax`: the whole rim (120 x 80 m), y down as in GRF's env frame, so
    the top touchline is at the top and the left team attacks to the right."""
    from matplotlib import patches
    cx, cy = football.RIM_X, football.RIM_Y  # the centre spot, in frame coordinates
    hx, hy = football.PITCH_HALF_X, football.PITCH_HALF_Y
    ax.set_xlim(0, 2 * cx)
    ax.set_ylim(2 * cy, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.add_patch(patches.Rectangle((0, 0), 2 * cx, 2 * cy, color=PITCH_COLOR, zorder=0))
    line = dict(fill=False, edgecolor=LINE_COLOR, lw=1.5, zorder=1)
    ax.add_patch(patches.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, **line))  # touch/goal lines
    ax.plot([cx, cx], [cy - hy, cy + hy], "-", color=LINE_COLOR, lw=1.5, zorder=1)  # halfway
    ax.add_patch(patches.Circle((cx, cy), football.CENTRE_CIRCLE_RADIUS, **line))
    for side in (-1, 1):
        goal_line = cx + side * hx
        box_x = goal_line if side < 0 else goal_line - football.BOX_DEPTH
        ax.add_patch(patches.Rectangle((box_x, cy - football.BOX_HALF_WIDTH), football.BOX_DEPTH,
                                       2 * football.BOX_HALF_WIDTH, **line))
        net_x = goal_line - football.GOAL_DEPTH if side < 0 else goal_line
        ax.add_patch(patches.Rectangle((net_x, cy - football.GOAL_HALF_WIDTH), football.GOAL_DEPTH,
                                       2 * football.GOAL_HALF_WIDTH, facecolor=NET_COLOR,
                                       edgecolor=LINE_COLOR, lw=1.5, zorder=1))
        ax.plot([goal_line] * 2, [cy - football.GOAL_HALF_WIDTH, cy + football.GOAL_HALF_WIDTH],
                "-", color=LINE_COLOR, lw=3, zorder=1)  # the mouth
    units = frame["units"]
    owner = -1
    for k, u in enumerate(units):
        if u["team"] == 2:
            owner = int(u.get("target", -1))
            continue
        color = TEAM_COLORS[u["team"]]
        keeper = u["unit_type"] == "goalkeeper"
        agent = u["unit_type"].startswith("agent_")
        ax.plot(u["x"], u["y"], "s" if keeper else "o", markersize=9, zorder=3,
                markerfacecolor=color, markeredgecolor=LINE_COLOR if agent else "black",
                markeredgewidth=2.0 if agent else 0.8)
        if agent:
            ax.text(u["x"], u["y"] - 1.8, u["unit_type"][len("agent_"):], color=LINE_COLOR,
                    fontsize=10, fontweight="bold", ha="center", va="bottom", zorder=4)
    for u in units:
        if u["team"] == 2:
            ax.plot(u["x"], u["y"], "o", markersize=6, markerfacecolor=LINE_COLOR,
                    markeredgecolor="black", markeredgewidth=1.0, zorder=5)
    with_ball = ("loose" if not 0 <= owner < len(units) else "%s %s" % (
        ("left", "right")[units[owner]["team"]], units[owner]["unit_type"]))
    ax.set_title("%sstep %d   ball: %s" % ((title + "   ") if title else "",
                                           frame["episode_step"], with_ball))


def focus_fire_actions(frame: dict, avail_actions, n_agents: int) -> List[int]:
    """The focus-fire script from a recorded frame and the masks: each agent attacks the
    available target with the lowest health + shield (medivacs heal the most damaged ally in
    range), the lowest index among equals so that the team shares a target, else moves toward the
    nearest living enemy (or stops). It approximates the server's script (core/envs/combat/
    scripted.h) from what a frame carries: without weapon ranges, it has no preference for
    targets already within reach."""
    import numpy as np
    units = frame["units"]
    allies = units[:n_agents]
    enemies = [u for u in units if u["team"] == 1]
    actions = []
    for i, mask in enumerate(np.asarray(avail_actions)):
        choices = np.flatnonzero(mask)
        if mask[0] and len(choices) == 1:  # dead: only no-op
            actions.append(0)
            continue
        targets = [a for a in choices if a >= 6]
        if targets:
            pool = allies if allies[i]["unit_type"] == "medivac" else enemies
            actions.append(int(min(targets, key=lambda a: (
                pool[a - 6]["health"] + pool[a - 6]["shield"]) / max(1.0, pool[a - 6]["health_max"]
                                                                    + pool[a - 6]["shield_max"])
                if pool is allies else pool[a - 6]["health"] + pool[a - 6]["shield"])))
            continue
        me = allies[i]
        living = [e for e in enemies if e["alive"]]
        if not living:
            actions.append(1 if mask[1] else int(choices[0]))
            continue
        goal = min(living, key=lambda e: (e["x"] - me["x"]) ** 2 + (e["y"] - me["y"]) ** 2)
        dx, dy = goal["x"] - me["x"], goal["y"] - me["y"]
        preference = ([4 if dx > 0 else 5, 2 if dy > 0 else 3] if abs(dx) >= abs(dy)
                      else [2 if dy > 0 else 3, 4 if dx > 0 else 5])
        move = next((a for a in preference if mask[a]), None)
        actions.append(int(move) if move is not None else (1 if mask[1] else int(choices[0])))
    return actions


def smac_heuristic_actions(frame: dict, avail_actions, n_agents: int, targets: List[int],
                           rest: bool = False) -> List[int]:
    """SMAC's heuristic AI (starcraft2.py get_agent_action_heuristic) from a recorded frame and
    the masks, as the server's smac-heuristic script (core/envs/scripted.h): each agent
    keeps its target in `targets` (one entry per agent, -1 at the start of an episode; updated in
    place) until it dies, then takes the closest living enemy (a marauder skips medivacs); a
    medivac keeps its ally until it is healed or dead, then takes the closest damaged one. In
    shoot range it attacks (heals); out of range it takes the available move pointing most nearly
    at the target, or with `rest` SMAC's heuristic_rest move (along the larger offset) and stops
    if the mask has none. Nothing to do: stop."""
    import numpy as np
    units = frame["units"]
    allies = units[:n_agents]
    enemies = [u for u in units if u["team"] == 1]
    actions = []
    for i, mask in enumerate(np.asarray(avail_actions)):
        me = allies[i]
        if not me["alive"]:
            actions.append(0)
            continue
        healer = me["unit_type"] == "medivac"
        pool = allies if healer else enemies

        def wanted(v):
            if not v["alive"]:
                return False
            if healer:
                return v["unit_type"] != "medivac" and v["health"] < v["health_max"]
            return not (me["unit_type"] == "marauder" and v["unit_type"] == "medivac")

        t = targets[i]
        if t < 0 or not pool[t]["alive"] or (healer and pool[t]["health"] >= pool[t]["health_max"]):
            t, best = -1, math.hypot(32.0, 32.0)
            for k, v in enumerate(pool):
                d = math.hypot(v["x"] - me["x"], v["y"] - me["y"])
                if wanted(v) and d < best:
                    t, best = k, d
            targets[i] = t
            if t < 0:
                actions.append(1)
                continue
        if mask[6 + t]:
            actions.append(6 + t)
            continue
        dx, dy = pool[t]["x"] - me["x"], pool[t]["y"] - me["y"]
        if rest:
            move = (4 if dx > 0 else 5) if abs(dx) > abs(dy) else (2 if dy > 0 else 3)
            actions.append(move if mask[move] else 1)
            continue
        best_move, best_dot = 1, 1e-6
        for move, (mx, my) in ((2, (0, 1)), (3, (0, -1)), (4, (1, 0)), (5, (-1, 0))):
            if mask[move] and mx * dx + my * dy > best_dot:
                best_move, best_dot = move, mx * dx + my * dy
        actions.append(best_move)
    return actions


def learning_curves(runs, path: str, title: str = "Test win rate") -> str:
    """Writes a PNG of test win rate against t_env: for each run CADP(C) (solid) and CADP(D)
    (dashed), or one curve for non-CADP runs, with the pruning start marked.

    `runs` maps a label to a list of metrics records (Run.metrics() or metrics.jsonl lines); a
    record's pruning start is where its phase first reads "pruning".
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, records) in enumerate(runs.items()):
        color = colors[k % len(colors)]
        curves = [("test_c_battle_won_mean", "-", " CADP(C)"), ("test_d_battle_won_mean", "--",
                                                                  " CADP(D)"),
                  ("test_battle_won_mean", "-", "")]
        for key, style, suffix in curves:
            points = [(r["t_env"], r[key]) for r in records if key in r]
            if points:
                xs, ys = zip(*points)
                ax.plot(xs, ys, style, color=color, label=label + suffix)
        start = next((r["t_env"] for r in records if r.get("phase") == "pruning"), None)
        if start is not None:
            ax.axvline(start, color=color, lw=0.8, ls=":", label="%s pruning starts" % label)
    ax.set_xlabel("t_env (environment steps)")
    ax.set_ylabel("test battle_won_mean")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def attention_heatmap(attention, path: str, title: str = "Confidence c_ij",
                      agent_names: Optional[Sequence[str]] = None) -> str:
    """Writes a PNG of confidence matrices [H, N, N] (or [N, N]): one heat map per head, rows the
    advised agent i, columns the adviser j, as in the paper's attention figure."""
    import numpy as np
    plt = _pyplot()
    a = np.asarray(attention, dtype=np.float32)
    if a.ndim == 2:
        a = a[None]
    heads, n = a.shape[0], a.shape[1]
    fig, axes = plt.subplots(1, heads, figsize=(3.2 * heads, 3.2), squeeze=False)
    names = list(agent_names) if agent_names else ["a%d" % i for i in range(n)]
    for h in range(heads):
        ax = axes[0][h]
        im = ax.imshow(a[h], vmin=0.0, vmax=1.0, cmap="viridis")
        ax.set_title("head %d" % h, fontsize=9)
        ax.set_xticks(range(n))
        ax.set_yticks(range(n))
        ax.set_xticklabels(names, fontsize=7)
        ax.set_yticklabels(names, fontsize=7)
        for i in range(n):
            for j in range(n):
                ax.text(j, i, "%.2f" % a[h, i, j], ha="center", va="center", fontsize=6,
                        color="w" if a[h, i, j] < 0.5 else "k")
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8)
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
