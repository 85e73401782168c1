"""End to end: the real server, driven through the Python client (EnvironmentService)."""
import grpc
import numpy as np
import pytest

from cadp_client import CadpError, Client
from cadp_client import _proto as pb

PAYOFFS = {
    "matrix/nonmonotonic": [[8, -12, -12], [-12, 0, 0], [-12, 0, 0]],
    "matrix/climbing": [[11, -30, 0], [-30, 7, 6], [0, 0, 5]],
    "matrix/penalty": [[10, 0, -100], [0, 2, 0], [-100, 0, 10]],
}


def test_health_is_serving(client):
    assert client.health() == "SERVING"


def test_reflection_lists_the_three_services(server):
    channel = grpc.insecure_channel(server.address)
    stub = pb.reflection_pb2_grpc.ServerReflectionStub(channel)
    request = pb.reflection_pb2.ServerReflectionRequest(list_services="")
    responses = list(stub.ServerReflectionInfo(iter([request]), timeout=10))
    names = {s.name for s in responses[0].list_services_response.service}
    assert {"cadp.v1.EnvironmentService", "cadp.v1.PolicyService",
            "cadp.v1.TrainingService", "grpc.health.v1.Health"} <= names
    channel.close()


def test_scenarios_include_the_matrix_games(client):
    names = {s.name for s in client.scenarios()}
    assert set(PAYOFFS) <= names
    spec = client.scenario("matrix/penalty").spec
    assert (spec.n_agents, spec.n_actions, spec.obs_size, spec.state_size) == (2, 3, 1, 2)
    assert spec.env_info()["obs_shape"] == 1


@pytest.mark.parametrize("scenario", sorted(PAYOFFS))
def test_every_cell_of_every_matrix_game(client, scenario):
    payoff = np.asarray(PAYOFFS[scenario], np.float32)
    with client.create_environments(scenario, count=9, seed=3) as envs:
        assert len(envs.env_ids) == 9
        batch = envs.reset()
        assert batch.obs.shape == (9, 2, 1) and batch.obs.dtype == np.float32
        assert batch.state.shape == (9, 2) and not batch.state.any()
        assert batch.avail_actions.shape == (9, 2, 3) and batch.avail_actions.all()
        joint = np.array([[a, b] for a in range(3) for b in range(3)], np.int32)
        batch = envs.step(joint)
        np.testing.assert_array_equal(batch.reward, payoff.reshape(-1))
        assert batch.terminated.all() and not batch.truncated.any()
        assert all(i["episode_step"] == 1 for i in batch.info)
        stats = envs.stats()
        assert stats["episodes"] == 9 and stats["steps"] == 9
        assert stats["mean_return"] == pytest.approx(float(payoff.mean()), rel=1e-6)


def test_step_info_is_the_scenarios_own_keys(client):
    """SMAC's info dict for combat (battle_won, dead_allies, dead_enemies, with their types), no
    family keys for the matrix games; the spec names them and the win key."""
    combat = client.scenario("combat/3m").spec
    assert combat.step_info_keys == ["battle_won", "dead_allies", "dead_enemies"]
    assert combat.win_key == "battle_won"
    with client.create_environments("combat/3m", count=1, seed=1) as envs:
        envs.reset()
        info = envs.step(np.ones((1, 3), np.int32)).info[0]  # everyone stops
        assert set(info) == {"battle_won", "dead_allies", "dead_enemies", "episode_limit",
                             "episode_step"}
        assert info["battle_won"] is False and isinstance(info["dead_allies"], int)
    matrix = client.scenario("matrix/penalty").spec
    assert matrix.step_info_keys == [] and matrix.win_key == ""
    with client.create_environments("matrix/penalty", count=1, seed=1) as envs:
        envs.reset()
        info = envs.step(np.zeros((1, 2), np.int32)).info[0]
        assert set(info) == {"episode_limit", "episode_step"}


def test_environments_are_closed_by_the_context_manager(client):
    with client.create_environments("matrix/climbing", count=2) as envs:
        ids = set(envs.env_ids)
        assert ids <= {e["env_id"] for e in client.list_environments()}
    assert not ids & {e["env_id"] for e in client.list_environments()}


def test_seeds_are_consecutive_and_reset_seeds_restart(client):
    with client.create_environments("combat/3m", count=3, seed=10) as envs:
        seeds = {e["env_id"]: e["seed"] for e in client.list_environments()}
        assert [seeds[i] for i in envs.env_ids] == [10, 11, 12]
        first = envs.reset()
        again = envs.reset(seeds=[10, 11, 12])
        np.testing.assert_array_equal(first.obs, again.obs)


def expect_code(code, fn, *args, **kwargs):
    with pytest.raises(CadpError) as e:
        fn(*args, **kwargs)
    assert e.value.code == code, e.value
    return e.value


def episode_step(client, env_id):
    return next(e for e in client.list_environments() if e["env_id"] == env_id)["episode_step"]


def test_errors_have_their_codes_and_change_nothing(client):
    expect_code(grpc.StatusCode.NOT_FOUND, client.create_environments, "matrix/nope")
    expect_code(grpc.StatusCode.INVALID_ARGUMENT, client.create_environments, "matrix/penalty",
                options={"sight_range": 9})
    with client.create_environments("matrix/penalty", count=2, seed=1) as envs:
        # Never reset: a state error.
        expect_code(grpc.StatusCode.FAILED_PRECONDITION, envs.step, [[0, 0], [0, 0]])
        envs.reset()
        err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, envs.step, [0, 0, 0])
        assert "expected 4 actions" in err.details
        err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, envs.step, [[0, 0], [0, 3]])
        assert envs.env_ids[1] in err.details and "agent 1" in err.details
        assert episode_step(client, envs.env_ids[0]) == 0  # the valid half was not stepped
        envs.step([[0, 0], [1, 1]])
        # The one-step episode ended: stepping again without a reset is a state error.
        expect_code(grpc.StatusCode.FAILED_PRECONDITION, envs.step, [[0, 0], [0, 0]])
    stub = client._env
    expect_code(grpc.StatusCode.NOT_FOUND, client._call, stub.StepEnvironments,
                pb.environment_pb2.StepEnvironmentsRequest(env_ids=["env-424242"], actions=[0, 0]))
    expect_code(grpc.StatusCode.NOT_FOUND, client._call, stub.CloseEnvironments,
                pb.environment_pb2.CloseEnvironmentsRequest(env_ids=["env-424242"]))
    assert client.health() == "SERVING"


def test_unavailable_action_names_env_agent_action_and_mask(client):
    with client.create_environments("combat/3m", seed=1) as envs:
        batch = envs.reset()
        avail = batch.avail_actions[0]
        agent, action = next((i, a) for i in range(avail.shape[0]) for a in range(avail.shape[1])
                             if not avail[i, a])
        actions = [int(np.flatnonzero(row)[0]) for row in avail]
        actions[agent] = action
        err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, envs.step, [actions])
        assert envs.env_ids[0] in err.details
        assert "agent %d" % agent in err.details and "action %d" % action in err.details
        assert "avail_actions[%d] = [" % agent in err.details
        assert episode_step(client, envs.env_ids[0]) == 0


def test_max_environments_is_resource_exhausted(fresh_server):
    s = fresh_server("--max_environments=3")
    with Client(s.address) as c:
        envs = c.create_environments("matrix/penalty", count=2)
        expect_code(grpc.StatusCode.RESOURCE_EXHAUSTED, c.create_environments, "matrix/penalty",
                    count=2)
        assert len(c.list_environments()) == 2
        envs.close()
        c.create_environments("matrix/penalty", count=3).close()



def test_sigterm_exits_zero(fresh_server):
    s = fresh_server()
    with Client(s.address) as c:
        assert c.health() == "SERVING"
    assert s.terminate(timeout=15) == 0


def test_sigint_exits_zero_with_a_client_connected(fresh_server):
    import signal
    s = fresh_server()
    c = Client(s.address)
    c.create_environments("matrix/penalty").reset()
    s.proc.send_signal(signal.SIGINT)
    assert s.proc.wait(timeout=15) == 0
    c.close()
