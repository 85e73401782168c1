"""The football family in the Python client: the scripted policies of cadp_client.football and
the football GIF of plot.render_episode."""
import numpy as np
import pytest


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


def colour_fractions(image, colours, tolerance=40):
    """The fraction of an RGB image's pixels within `tolerance` (per channel) of each colour."""
    from matplotlib.colors import to_rgb
    rgb = np.asarray(image.convert("RGB"), dtype=np.int32)
    out = []
    for c in colours:
        ref = np.array([round(255 * v) for v in to_rgb(c)])
        out.append(float(np.mean(np.all(np.abs(rgb - ref) <= tolerance, axis=-1))))
    return out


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
