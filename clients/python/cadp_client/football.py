"""Football frames and scripted football policies, computed client-side from recorded frames:
what `python -m cadp_client render` and `env-script` play on the football/ scenarios.

A football frame (core/envs/football/football_env.h, FootballEnv::CurrentFrame) holds every
player (team 0 left, team 1 right, left players first; unit_type the role, or "agent_<i>" for the
player agent i controls) and then the ball (team 2, unit_type "ball", target the owner's index in
the frame's units, -1 while loose), in metres from the top-left corner of the rim: X + RIM_X,
Y + RIM_Y (map 120 x 80). The scripts below are ports of core/envs/football/football_scripts.cc,
which reads the simulator's env-oriented metre frame (X towards the right goal, Y down, the
centre spot at 0), so positions are converted back by subtracting RIM_X and RIM_Y.

>>> policy = scripted_policy("pass-then-shoot")
>>> batch, step = envs.reset(), 0             # environments created with record_frames=True
>>> while not batch.done[0]:
...     batch = envs.step([policy(envs.frames()[-1], step)])
...     step += 1
"""
import math
from typing import Callable, List, NamedTuple

# GRF's default action set (football_env.h Action), the ones the scripts press.
IDLE, LEFT, TOP_LEFT, TOP, TOP_RIGHT, RIGHT, BOTTOM_RIGHT, BOTTOM, BOTTOM_LEFT = range(9)
SHORT_PASS, SHOT, SPRINT = 11, 12, 13

# Pitch geometry in metres (football-sim.md section 1; football_env.h). Lines are drawn at the
# pitch's half sizes; a goal counts once the ball's centre passes GOAL_LINE_X + 0.17.
RIM_X, RIM_Y = 60.0, 40.0            # the frame's origin: players may stand out to the rim
PITCH_HALF_X, PITCH_HALF_Y = 55.0, 36.0
GOAL_HALF_WIDTH, GOAL_DEPTH = 3.7, 2.55
BOX_DEPTH, BOX_HALF_WIDTH = 16.5, 20.15  # the penalty box (keeper hands, the AI's "box")
CENTRE_CIRCLE_RADIUS = 9.15
# The scripts' goal centre: run-and-shoot shoots within SHOT_RANGE of (GOAL_X, 0), pass-then-shoot
# within RECEIVER_SHOT_RANGE or after RECEIVER_MAX_CARRY steps on the ball.
GOAL_X = 55.0
SHOT_RANGE, RECEIVER_SHOT_RANGE, RECEIVER_MAX_CARRY = 12.0, 14.0, 6

# pass-and-square squares once the keeper is within SQUARE_KEEPER_RANGE, or after SQUARE_MAX_CARRY.
SQUARE_KEEPER_RANGE, SQUARE_MAX_CARRY = 6.0, 12

POLICIES = ("random", "run-and-shoot", "pass-then-shoot", "pass-and-square")


def is_football_frame(frame: dict) -> bool:
    """True for a football frame: one that carries the ball (team 2, unit_type "ball"). Combat
    frames have teams 0 and 1 only."""
    return any(u["team"] == 2 and u["unit_type"] == "ball" for u in frame["units"])


class Pitch(NamedTuple):
    """One frame in the simulator's frame: players' (X, Y) in metres by unit index, the ball's
    owner (a unit index, -1 loose), each agent's unit index and the first right player's index."""
    xy: List[tuple]
    owner: int
    agents: List[int]
    first_right: int

    @staticmethod
    def of(frame: dict) -> "Pitch":
        units = frame["units"]
        ball = next((u for u in units if u["team"] == 2 and u["unit_type"] == "ball"), None)
        if ball is None:
            raise ValueError("not a football frame: no ball among the units")
        agents = sorted((int(u["unit_type"][len("agent_"):]), k) for k, u in enumerate(units)
                        if u["unit_type"].startswith("agent_"))
        return Pitch(xy=[(u["x"] - RIM_X, u["y"] - RIM_Y) for u in units],
                     owner=int(ball["target"]), agents=[k for _, k in agents],
                     first_right=sum(1 for u in units if u["team"] == 0))


def run_and_shoot_actions(frame: dict, step: int) -> List[int]:
    """run-and-shoot (football-sim.md T3): every agent presses right at step 0 and sprint at step
    1 (both sticky), then right again; the carrier shoots once within SHOT_RANGE metres of the
    goal centre. `step` is the episode step the actions are for (0 after a reset)."""
    pitch = Pitch.of(frame)
    actions = []
    for p in pitch.agents:
        x, y = pitch.xy[p]
        if step == 0:
            actions.append(RIGHT)
        elif step == 1:
            actions.append(SPRINT)
        elif pitch.owner == p and math.hypot(GOAL_X - x, y) < SHOT_RANGE:
            actions.append(SHOT)
        else:
            actions.append(RIGHT)
    return actions


def stick_towards(dx: float, dy: float) -> int:
    """The stick direction (action 1..8) closest to (dx, dy) metres; y points down."""
    octant = int(round(math.atan2(dy, dx) / (math.pi / 4))) % 8
    return (RIGHT, BOTTOM_RIGHT, BOTTOM, BOTTOM_LEFT, LEFT, TOP_LEFT, TOP, TOP_RIGHT)[octant]


class _OpeningPass:
    """T5 and T6's opening, with the plan kept between calls: the carrier (agent 0) waits three
    steps for the centre-back (the second right player) to commit, then short-passes to the
    attacker on the side away from him (agent 2 starts on top, agent 1 below), who has started his
    diagonal run. Three agents only (ValueError otherwise, as the server's scripts refuse
    counterattack_easy). A call at step 0 starts a new plan."""

    name = ""

    def __init__(self):
        self.receiver = -1  # the agent the pass went to, -1 before the pass
        self.carried = 0    # steps the receiver has owned the ball

    def _opening(self, frame: dict, step: int):
        """(pitch, actions, done): done is False while the opening still sets the actions."""
        if step == 0:
            self.__init__()
        pitch = Pitch.of(frame)
        if len(pitch.agents) != 3:
            raise ValueError("the %s script is 3_vs_1_with_keeper's (three agents, agent 0 "
                             "starting with the ball); this scenario has %d agents"
                             % (self.name, len(pitch.agents)))
        actions = [IDLE] * 3
        if self.receiver >= 0:
            return pitch, actions, True
        cb_y = pitch.xy[pitch.first_right + 1][1]
        carrier_y = pitch.xy[pitch.agents[0]][1]
        free = 2 if cb_y >= carrier_y else 1
        if step >= 3:
            actions[free] = BOTTOM_RIGHT if free == 2 else TOP_RIGHT  # starts his run
        if step == 3:
            actions[0] = TOP_RIGHT if free == 2 else BOTTOM_RIGHT
        if step == 4:
            actions[0] = SHORT_PASS
        if step == 5:
            self.receiver = free
        return pitch, actions, False


class PassThenShoot(_OpeningPass):
    """pass-then-shoot (football-sim.md T5): after the opening pass the receiver carries the ball
    on the diagonal until RECEIVER_SHOT_RANGE metres out (at most RECEIVER_MAX_CARRY steps), turns
    the stick towards the far post and shoots; the third agent runs right."""

    name = "pass-then-shoot"

    def __init__(self):
        super().__init__()
        self.shoot_at = -1  # the carried step at which he turns the stick, then shoots

    def __call__(self, frame: dict, step: int) -> List[int]:
        pitch, actions, done = self._opening(frame, step)
        if not done:
            return actions
        p = pitch.agents[self.receiver]
        x, y = pitch.xy[p]
        actions[3 - self.receiver] = RIGHT
        if pitch.owner == p:
            self.carried += 1
        top = y < 0
        if self.shoot_at < 0 and self.carried > 0 and (
                math.hypot(GOAL_X - x, y) < RECEIVER_SHOT_RANGE
                or self.carried >= RECEIVER_MAX_CARRY):
            self.shoot_at = self.carried
        if self.carried == 0:
            actions[self.receiver] = BOTTOM_RIGHT if top else TOP_RIGHT  # the magnet brings him
        elif self.shoot_at < 0:
            actions[self.receiver] = (BOTTOM_RIGHT if y < -2 else TOP_RIGHT if y > 2 else RIGHT)
        elif self.carried == self.shoot_at:
            actions[self.receiver] = BOTTOM if top else TOP  # the stick towards the far post
        elif self.carried == self.shoot_at + 1:
            actions[self.receiver] = SHOT
        return actions


class PassAndSquare(_OpeningPass):
    """pass-and-square (football-sim.md T6): after the opening pass the receiver walks the ball
    towards (50, 0) m until the keeper comes within SQUARE_KEEPER_RANGE metres (or
    SQUARE_MAX_CARRY steps), then short-passes across to the third agent, who has run to
    (46, +-4) m on the far side and shoots first time (the press buffered while the ball
    travels)."""

    name = "pass-and-square"

    def __init__(self):
        super().__init__()
        self.phase = 0  # 0 carry, 1 pass pressed, 2 released, 3 shot pressed

    def __call__(self, frame: dict, step: int) -> List[int]:
        pitch, actions, done = self._opening(frame, step)
        if not done:
            return actions
        r, o = self.receiver, 3 - self.receiver
        p, q = pitch.agents[r], pitch.agents[o]
        (x, y), (ox, oy) = pitch.xy[p], pitch.xy[q]
        kx, ky = pitch.xy[pitch.first_right]
        tx, ty = 46.0, 4.0 if y < 0 else -4.0  # the far side of the goal, 9 m out
        if math.hypot(tx - ox, ty - oy) > 1.0:
            actions[o] = stick_towards(tx - ox, ty - oy)
        if self.phase == 0:
            if pitch.owner == p:
                self.carried += 1
            if self.carried == 0:
                actions[r] = BOTTOM_RIGHT if y < 0 else TOP_RIGHT  # the magnet brings him
            elif (math.hypot(kx - x, ky - y) < SQUARE_KEEPER_RANGE
                  or self.carried >= SQUARE_MAX_CARRY):
                actions[r] = stick_towards(ox - x, oy - y)  # the keeper is drawn: aim across
                self.phase = 1
            else:
                actions[r] = stick_towards(50.0 - x, -y)
        elif self.phase == 1:
            actions[r] = SHORT_PASS
            self.phase = 2
        elif self.phase == 2:
            if pitch.owner != p:  # the pass is away: a first-time shot
                actions[o] = SHOT
                self.phase = 3
        elif pitch.owner == q:
            actions[o] = SHOT
        return actions


def scripted_policy(name: str) -> Callable[[dict, int], List[int]]:
    """The scripted football policy `name` ("run-and-shoot", "pass-then-shoot" or
    "pass-and-square") as a function (frame, episode step) -> one action per agent; a new one for
    each environment, since the passing scripts keep a plan. ValueError for any other name
    ("random" needs the masks: the CLI plays it for every family)."""
    if name == "run-and-shoot":
        return run_and_shoot_actions
    if name == "pass-then-shoot":
        return PassThenShoot()
    if name == "pass-and-square":
        return PassAndSquare()
    raise ValueError("no scripted football policy %r (%s)" % (
        name, ", ".join(p for p in POLICIES if p != "random")))
