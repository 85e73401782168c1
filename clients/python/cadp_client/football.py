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
IDLE, TOP, TOP_RIGHT, RIGHT, BOTTOM_RIGHT, BOTTOM = 0, 3, 4, 5, 6, 7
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

POLICIES = ("random", "run-and-shoot", "pass-then-shoot")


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


class PassThenShoot:
    """pass-then-shoot (football-sim.md T5), with its plan kept between calls: the carrier (agent
    0) waits three steps for the centre-back (the second right player) to commit, then
    short-passes to the attacker on the side away from him (agent 2 starts on top, agent 1
    below), who has started his diagonal run; the receiver carries the ball on the diagonal until
    RECEIVER_SHOT_RANGE metres out (at most RECEIVER_MAX_CARRY steps), turns the stick towards the
    far post and shoots; the third agent runs right. Three agents only (ValueError otherwise, as
    the server's script refuses counterattack_easy). A call at step 0 starts a new plan."""

    def __init__(self):
        self.receiver = -1  # the agent the pass went to, -1 before the pass
        self.carried = 0    # steps the receiver has owned the ball
        self.shoot_at = -1  # the carried step at which he turns the stick, then shoots

    def __call__(self, frame: dict, step: int) -> List[int]:
        if step == 0:
            self.__init__()
        pitch = Pitch.of(frame)
        if len(pitch.agents) != 3:
            raise ValueError("the pass-then-shoot script is 3_vs_1_with_keeper's (three agents, "
                             "agent 0 starting with the ball); this scenario has %d agents"
                             % len(pitch.agents))
        actions = [IDLE] * 3
        if self.receiver < 0:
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


def scripted_policy(name: str) -> Callable[[dict, int], List[int]]:
    """The scripted football policy `name` ("run-and-shoot" or "pass-then-shoot") as a function
    (frame, episode step) -> one action per agent; a new one for each environment, since
    pass-then-shoot keeps a plan. ValueError for any other name ("random" needs the masks: the
    CLI plays it for every family)."""
    if name == "run-and-shoot":
        return run_and_shoot_actions
    if name == "pass-then-shoot":
        return PassThenShoot()
    raise ValueError("no scripted football policy %r (%s)" % (
        name, ", ".join(p for p in POLICIES if p != "random")))
