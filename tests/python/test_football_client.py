"""The football family in the Python client: the scripted policies of cadp_client.football against
cadpctl env-script's C++ scripts, the football GIF of plot.render_episode, and the CLI's checks
that a policy belongs to the scenario's family."""
import json
import re
import subprocess

import numpy as np
import pytest

from conftest import CADPCTL
from test_python_cli import cli

SCENARIOS = ("football/academy_3_vs_1_with_keeper", "football/academy_counterattack_easy")


def frame(players, owner, step=0):
    """A football frame of players (team, unit_type, X, Y) in the simulator's metre frame, the ball
    at the feet of unit `owner` (loose at the centre spot for -1)."""
    from cadp_client import football
    units = [{"team": t, "unit_type": kind, "x": x + football.RIM_X, "y": y + football.RIM_Y,
              "alive": True, "target": -1} for t, kind, x, y in players]
    bx, by = (units[owner]["x"], units[owner]["y"]) if owner >= 0 else (60.0, 40.0)
    units.append({"team": 2, "unit_type": "ball", "x": bx, "y": by, "alive": True,
                  "target": owner})
    return {"episode_step": step, "map_width": 120.0, "map_height": 80.0, "units": units}


# 3 vs 1's layout: our keeper, agents 0-2 (agent 2 on top, Y < 0), their keeper and centre-back.
def three_vs_one(carrier_x, cb_y=0.0, owner=1):
    return frame([(0, "goalkeeper", -45, 0), (0, "agent_0", carrier_x, 0),
                  (0, "agent_1", carrier_x + 5, 17), (0, "agent_2", carrier_x + 5, -17),
                  (1, "goalkeeper", 54, 0), (1, "centre_back", 41, cb_y)], owner)


def test_run_and_shoot_runs_right_sprints_and_shoots_near_goal():
    from cadp_client import football
    far, near = three_vs_one(42.5), three_vs_one(44.0)  # 12.5 m and 11 m from the goal centre
    assert football.run_and_shoot_actions(near, 0) == [football.RIGHT] * 3
    assert football.run_and_shoot_actions(near, 1) == [football.SPRINT] * 3
    assert football.run_and_shoot_actions(far, 5) == [football.RIGHT] * 3
    assert football.run_and_shoot_actions(near, 5) == [football.SHOT, football.RIGHT,
                                                       football.RIGHT]
    loose = three_vs_one(44.0, owner=-1)  # nobody shoots without the ball
    assert football.run_and_shoot_actions(loose, 5) == [football.RIGHT] * 3


@pytest.mark.parametrize("cb_y, receiver, carrier_turn", [(-1.0, 1, 6), (1.0, 2, 4)])
def test_pass_then_shoot_passes_away_from_the_centre_back(cb_y, receiver, carrier_turn):
    from cadp_client import football
    policy = football.PassThenShoot()
    f = three_vs_one(33.0, cb_y=cb_y)
    plan = [policy(f, step) for step in range(6)]
    run = football.BOTTOM_RIGHT if receiver == 2 else football.TOP_RIGHT
    assert plan[0] == plan[1] == plan[2] == [football.IDLE] * 3  # waits for the CB
    assert plan[3][0] == carrier_turn and plan[3][receiver] == run  # his run starts
    assert plan[4][0] == football.SHORT_PASS
    assert policy.receiver == receiver and plan[5][3 - receiver] == football.IDLE
    # The pass arrives: the receiver carries it until 14 m out, turns to the far post, shoots.
    near = three_vs_one(33.0, cb_y=cb_y, owner=1 + receiver)
    near["units"][1 + receiver]["x"], near["units"][1 + receiver]["y"] = 60 + 43.0, 40 + 3.0
    turn = policy(near, 6)
    assert turn[receiver] == football.TOP and turn[3 - receiver] == football.RIGHT
    assert policy(near, 7)[receiver] == football.SHOT
    policy(f, 0)
    assert policy.receiver == -1  # a new episode, a new plan


@pytest.mark.parametrize("scenario, policy", [(SCENARIOS[0], "run-and-shoot"),
                                              (SCENARIOS[0], "pass-then-shoot"),
                                              (SCENARIOS[0], "pass-and-square"),
                                              (SCENARIOS[1], "run-and-shoot")])
def test_python_scripts_play_cadpctl_env_script_episodes(server, scenario, policy):
    """The ports read the frames' positions, the C++ scripts the simulator's: on the same seeded
    episodes (cadpctl env-script's seeding) they reach the same wins, returns and lengths."""
    args = [scenario, policy, "--episodes", "25", "--seed", "4", "--json"]
    native = subprocess.run([CADPCTL, "env-script", *args], capture_output=True, text=True,
                            timeout=120)
    assert native.returncode == 0, native.stderr
    ours = cli("--address", server.address, "env-script", *args)
    assert ours.returncode == 0, ours.stderr
    expected, got = json.loads(native.stdout), json.loads(ours.stdout)
    assert got["episodes"] == expected["episodes"] == 25
    assert got["mean_length"] == pytest.approx(expected["mean_length"], abs=1e-3)
    assert got["win_rate"] == pytest.approx(expected["win_rate"], abs=1e-6)
    assert got["mean_return"] == pytest.approx(expected["mean_return"], abs=1e-4)


def test_pass_then_shoot_refuses_counterattack_as_the_server_does(server):
    """Its plan is 3 vs 1's (carrier agent 0, receivers 1 and 2): on counterattack_easy's four
    agents both the C++ script and the port refuse, with the same reason."""
    args = [SCENARIOS[1], "pass-then-shoot", "--episodes", "2"]
    native = subprocess.run([CADPCTL, "env-script", *args], capture_output=True, text=True,
                            timeout=60)
    ours = cli("--address", server.address, "env-script", *args)
    for proc in (native, ours):
        assert proc.returncode != 0 and proc.stdout == ""
        assert "3_vs_1_with_keeper's (three agents" in proc.stderr
        assert "this scenario has 4 agents" in proc.stderr


def test_env_script_prints_env_randoms_fields(server):
    proc = cli("--address", server.address, "env-script", SCENARIOS[0], "random", "--episodes",
               "5", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    assert re.fullmatch(r"episodes=5 mean_return=-?\d+\.\d{4} win_rate=\d\.\d{4} "
                        r"mean_length=\d+\.\d{2}\n", proc.stdout), proc.stdout


def test_env_random_plays_football(server):
    proc = cli("--address", server.address, "env-random", SCENARIOS[1], "--episodes", "3")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("episodes=3 ")


@pytest.mark.parametrize("command", [
    ["render", SCENARIOS[0], "--policy", "focus-fire", "--out", "x.gif"],
    ["env-script", SCENARIOS[1], "smac-heuristic"],
    ["render", "combat/3m", "--policy", "run-and-shoot", "--out", "x.gif"],
    ["env-script", "combat/3m", "pass-then-shoot"],
])
def test_a_policy_of_the_other_family_is_a_clear_error(server, tmp_path, command):
    out = tmp_path / "x.gif"
    proc = cli("--address", server.address, *[str(out) if a == "x.gif" else a for a in command])
    family, other = (("football", "combat") if command[1].startswith("football/")
                     else ("combat", "football"))
    assert proc.returncode == 1 and proc.stdout == ""
    assert "is a %s policy; %s (%s) takes random, " % (other, command[1], family) in proc.stderr
    assert not out.exists()


def colour_fractions(image, colours, tolerance=40):
    """The fraction of an RGB image's pixels within `tolerance` (per channel) of each colour."""
    from matplotlib.colors import to_rgb
    rgb = np.asarray(image.convert("RGB"), dtype=np.int32)
    out = []
    for c in colours:
        ref = np.array([round(255 * v) for v in to_rgb(c)])
        out.append(float(np.mean(np.all(np.abs(rgb - ref) <= tolerance, axis=-1))))
    return out


@pytest.mark.parametrize("scenario, policy", [(SCENARIOS[0], "pass-then-shoot"),
                                              (SCENARIOS[1], "run-and-shoot")])
def test_render_draws_a_football_episode(server, tmp_path, scenario, policy):
    from PIL import Image
    from cadp_client import plot
    out = tmp_path / "football.gif"
    proc = cli("--address", server.address, "render", scenario, "--policy", policy, "--out",
               str(out), "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    n_frames = int(re.search(r": (\d+) frames", proc.stdout).group(1))
    assert "goal " in proc.stdout  # football's win key
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == n_frames > 2
        im.seek(1)
        pitch, left, right, lines = colour_fractions(
            im, [plot.PITCH_COLOR, plot.TEAM_COLORS[0], plot.TEAM_COLORS[1], plot.LINE_COLOR],
            tolerance=25)
    assert pitch > 0.6  # the pitch fills the picture
    assert left > 2e-4 and right > 1e-4  # both teams' players (counted in pixels)
    assert lines > 5e-3  # touchlines, halfway line, boxes, goals


def test_combat_frames_are_not_drawn_as_a_pitch(client, tmp_path):
    from PIL import Image
    from cadp_client import football, plot
    with client.create_environments("combat/3m", seed=1, record_frames=True) as envs:
        envs.reset()
        envs.step([[1, 1, 1]])
        frames = envs.frames()
    assert not football.is_football_frame(frames[0])
    with Image.open(plot.render_episode(frames, str(tmp_path / "b.gif"))) as im:
        assert im.n_frames == 2 and im.size == (480, 480)  # combat's square view
        (pitch,) = colour_fractions(im, [plot.PITCH_COLOR], tolerance=10)
    assert pitch < 0.01
