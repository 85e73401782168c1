"""Client-hosted environments (issue 18) end to end: a Python host serves a scenario remote/<name>
over EnvironmentService.HostEnvironments; the real server lists it, trains on it, and pauses a
run when its host disconnects, misses a deadline or answers malformed data, resuming when a host
with the same spec registers again. The environments here are test doubles with SMAC's
StarCraft2Env interface (smac is not installed), one of them forwarding a native combat/3m."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import grpc
import numpy as np
import pytest

from cadp_client import CadpError, Client, host
from cadp_client._proto import environment_pb2 as env_pb
from cadp_client._proto import environment_pb2_grpc
from cadp_client.tensors import from_numpy
from bench_hosted_env import Forwarded  # bench/: conftest puts it on sys.path
from conftest import ROOT, wait_until


class Coordination:
    """A one-step, two-agent game with SMAC's interface: the observation points at one of three
    actions, and each agent that picks it earns 0.5 (won when both do). `hooks` change a step's
    outputs (faults)."""

    def __init__(self, seed=0, hooks=None):
        self.rng = np.random.default_rng(seed)
        self.hooks = hooks if hooks is not None else {}
        self.target = 0
        self.t = 0
        self.closed = False

    def get_env_info(self):
        return {"n_agents": 2, "n_actions": 3, "obs_shape": 3, "state_shape": 3,
                "episode_limit": 1, "unit_dim": 0}

    def reset(self):
        self.target = int(self.rng.integers(3))
        self.t = 0
        return self.get_obs(), self.get_state()

    def step(self, actions):
        if "step" in self.hooks:
            self.hooks["step"](self)
        self.t += 1
        hits = sum(int(a) == self.target for a in actions)
        return 0.5 * hits, True, {"battle_won": hits == 2}

    def get_obs(self):
        obs = [np.eye(3, dtype=np.float32)[self.target]] * 2
        if "obs" in self.hooks:
            obs = self.hooks["obs"](self, obs)
        return obs

    def get_state(self):
        return np.eye(3, dtype=np.float32)[self.target]

    def get_avail_actions(self):
        avail = [[1, 1, 1], [1, 1, 1]]
        if "avail" in self.hooks:
            avail = self.hooks["avail"](self, avail)
        return avail

    def close(self):
        self.closed = True


TINY = {"learner.batch_size": 8, "learner.buffer_size": 200, "agent.hidden_dim": 16,
        "agent.attention_embed_dim": 8, "agent.attention_heads": 2, "mixer.qmix.embed_dim": 8,
        "evaluation.test_interval": 200, "evaluation.test_episodes": 2, "runner.parallel_envs": 2,
        "log_interval_t_env": 100, "learner.target_update_interval_episodes": 20,
        "exploration.epsilon_anneal_t_env": 300}


def overrides(**extra):
    out = dict(TINY)
    out.update({k.replace("__", "."): v for k, v in extra.items()})
    return out


def wait_state(run, states, timeout=120):
    return wait_until(lambda: run.info() if run.info()["state"] in states else None, timeout,
                      "run %s to be %s" % (run.run_id, states))


def test_listed_while_hosted_and_gone_after(client):
    envs = []
    with host(client, "remote/listed", lambda: envs.append(Coordination()) or envs[-1],
              slots=2) as h:
        s = client.scenario("remote/listed")
        assert (s.spec.n_agents, s.spec.n_actions, s.spec.obs_size, s.spec.state_size,
                s.spec.episode_limit) == (2, 3, 3, 3, 1)
        assert s.spec.step_info_keys == ["battle_won", "dead_allies", "dead_enemies"]
        assert s.spec.win_key == "battle_won"
        assert h.spec.action_names == ["action_0", "action_1", "action_2"]
        # Environments of a hosted scenario through EnvironmentService, as a native one's.
        with client.create_environments("remote/listed", count=2, seed=5) as e:
            batch = e.reset()
            assert batch.obs.shape == (2, 2, 3)
            batch = e.step([[0, 0], [1, 1]])
            assert batch.terminated.tolist() == [True, True]
            with pytest.raises(CadpError) as full:
                client.create_environments("remote/listed")
            assert full.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert "all 2 slots" in full.value.details
        # A run needs runner.parallel_envs slots plus its test slots (2 here); one of the two is
        # taken.
        with pytest.raises(CadpError) as small:
            with client.create_environments("remote/listed"):
                client.create_run("qmix", "remote/listed", overrides=overrides(
                    **{"runner.parallel_envs": 1}))
        assert small.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED, small.value
        # A second host of the same live name.
        with pytest.raises(CadpError) as twice:
            host(client, "remote/listed", Coordination)
        assert twice.value.code == grpc.StatusCode.ALREADY_EXISTS
    assert all(e.closed for e in envs)
    assert "remote/listed" not in [s.name for s in client.scenarios("remote/")]


def test_bad_registrations_are_refused(client):
    for name, code in (("mine", grpc.StatusCode.INVALID_ARGUMENT),
                       ("remote/", grpc.StatusCode.INVALID_ARGUMENT),
                       ("remote/a b", grpc.StatusCode.INVALID_ARGUMENT)):
        with pytest.raises(CadpError) as e:
            host(client, name, Coordination)
        assert e.value.code == code, (name, e.value)

    class NoAgents(Coordination):
        def get_env_info(self):
            return dict(super().get_env_info(), n_agents=0)
    with pytest.raises(CadpError) as e:
        host(client, "remote/none", NoAgents)
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "n_agents" in e.value.details


def raw_stream(client, first):
    """A HostEnvironments call driven by hand: returns (send, responses)."""
    outgoing = []
    cond = threading.Condition()

    def requests():
        yield first
        while True:
            with cond:
                cond.wait_for(lambda: outgoing)
                m = outgoing.pop(0)
            if m is None:
                return
            yield m

    def send(m):
        with cond:
            outgoing.append(m)
            cond.notify()
    stub = environment_pb2_grpc.EnvironmentServiceStub(client._channel)
    return send, stub.HostEnvironments(requests(), timeout=60)


def test_the_first_message_must_be_a_registration(client):
    send, responses = raw_stream(client, env_pb.HostEnvironmentsRequest(
        reply=env_pb.HostReply(command_id=1)))
    with pytest.raises(grpc.RpcError) as e:
        next(responses)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "must be a registration" in e.value.details()
    send(None)


def coordination_spec():
    return env_pb.EnvironmentSpec(n_agents=2, n_actions=3, obs_size=3, state_size=3,
                                  episode_limit=1, step_info_keys=["battle_won"],
                                  win_key="battle_won")


def reply_for(command, obs=None):
    r = env_pb.HostReply(command_id=command.command_id, slot=command.slot)
    r.observations.CopyFrom(from_numpy(np.zeros((2, 3)) if obs is None else obs))
    r.state.CopyFrom(from_numpy(np.zeros(3)))
    r.avail_actions.CopyFrom(from_numpy(np.ones((2, 3)), dtype=np.uint8))
    if command.kind == env_pb.HOST_COMMAND_KIND_STEP:
        r.terminated = True
        r.info_values.append(0.0)
    return r


def test_a_reply_to_the_wrong_command_faults_the_slot(client):
    send, responses = raw_stream(client, env_pb.HostEnvironmentsRequest(
        registration=env_pb.HostRegistration(scenario="remote/raw", spec=coordination_spec(),
                                              slots=1)))
    ack = next(responses)
    assert ack.registered.scenario == "remote/raw"
    assert list(ack.registered.spec.action_names) == ["action_0", "action_1", "action_2"]
    result = {}

    def reset():
        try:
            with client.create_environments("remote/raw", seed=3) as envs:
                envs.reset()
        except CadpError as e:
            result["error"] = e
    t = threading.Thread(target=reset)
    t.start()
    command = next(responses).command
    assert command.kind == env_pb.HOST_COMMAND_KIND_RESET
    assert command.HasField("seed") and command.seed == 3  # the construction seed
    wrong = reply_for(command)
    wrong.command_id = command.command_id + 1000
    send(env_pb.HostEnvironmentsRequest(reply=wrong))
    t.join(30)
    e = result["error"]
    assert e.code == grpc.StatusCode.UNAVAILABLE
    assert "remote/raw slot 0" in e.details and "the reply is to command" in e.details
    # A reply naming a slot the host does not have ends the stream.
    bad = reply_for(command)
    bad.slot = 4
    send(env_pb.HostEnvironmentsRequest(reply=bad))
    with pytest.raises(grpc.RpcError) as ended:
        for _ in responses:
            pass
    assert ended.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "slot 4" in ended.value.details()
    send(None)


def fault_case(client, name, hooks, expected, command_timeout=30.0):
    """A run on a host whose environments misbehave once `hooks` are armed: the run pauses
    with `expected` in its error (naming scenario and slot), the server still serves, and a
    host that registers again (well-behaved) resumes it to its end."""
    armed = threading.Event()

    def gated(f):  # the hook once armed; before, what the environment gave (or nothing)
        return lambda env, *given: f(env, *given) if armed.is_set() else (
            given[0] if given else None)
    live = {k: gated(f) for k, f in hooks.items()}
    h = host(client, name, lambda: Coordination(hooks=live), slots=4,
             command_timeout=command_timeout)
    run = client.create_run("qmix", name, overrides=overrides(t_max=600), start=True)
    wait_until(lambda: run.info()["t_env"] >= 50 or None, 60, "the run to start")
    armed.set()
    info = wait_state(run, ["PAUSED"])
    assert expected in info["error"], info
    assert "%s slot " % name in info["error"], info
    assert "environment fault" in info["error"], info
    # The server keeps serving other clients.
    with client.create_environments("matrix/penalty") as envs:
        envs.reset()
    armed.clear()
    # The same host is still connected: a second host of the name is refused; a different spec
    # too, with INVALID_ARGUMENT.
    h.close()

    class Wider(Coordination):
        def get_env_info(self):
            return dict(super().get_env_info(), obs_shape=4)
    with pytest.raises(CadpError) as other:
        host(client, name, Wider)
    assert other.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "obs_size 3 != 4" in other.value.details
    assert run.info()["state"] == "PAUSED"
    with host(client, name, Coordination, slots=4):
        info = run.wait(timeout=120)
    assert info["state"] == "COMPLETED", info
    assert info["t_env"] > 600
    return run


def test_disconnect_mid_run_pauses_and_reregistration_resumes(client):
    gate = threading.Event()

    def hang(env):  # the host is cut while a step waits for it
        gate.wait(5)
    armed_close = {}
    h = host(client, "remote/cut", lambda: Coordination(hooks={"step": lambda e: (
        armed_close.get("on") and (hang(e)))}), slots=4)
    run = client.create_run("qmix", "remote/cut", overrides=overrides(t_max=600), start=True)
    wait_until(lambda: run.info()["t_env"] >= 50 or None, 60, "the run to start")
    armed_close["on"] = True
    time.sleep(0.3)
    h.close()  # disconnects with a step outstanding
    gate.set()
    info = wait_state(run, ["PAUSED"])
    assert "remote/cut slot " in info["error"] and "stream" in info["error"], info
    before = run.info()["t_env"]
    with host(client, "remote/cut", Coordination, slots=4):
        info = run.wait(timeout=120)
    assert info["state"] == "COMPLETED", info
    assert info["t_env"] > before


def test_the_cli_host_killed_mid_run(client, server):
    """`python -m cadp_client host module:factory --name remote/x`, SIGKILLed while a run trains
    on it: the run pauses naming the slot; a host registering again resumes it."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.join(ROOT, "clients", "python"), os.path.join(ROOT, "bench"),
         os.path.dirname(os.path.abspath(__file__))]))
    proc = subprocess.Popen([sys.executable, "-m", "cadp_client", "--address", server.address,
                             "host", "test_hosted:Coordination", "--name", "remote/cli",
                             "--slots", "4"], stdout=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith("hosting remote/cli (4 slots; agents=2 actions=3"), line
        run = client.create_run("qmix", "remote/cli", overrides=overrides(t_max=3000),
                                start=True)
        wait_until(lambda: run.info()["t_env"] >= 100 or None, 60, "the run to start")
        proc.kill()
    finally:
        proc.kill()
        proc.wait()
    info = wait_state(run, ["PAUSED"])
    assert "remote/cli slot " in info["error"] and "stream" in info["error"], info
    assert "remote/cli" not in [s.name for s in client.scenarios("remote/")]
    with host(client, "remote/cli", Coordination, slots=4):
        info = run.wait(timeout=120)
    assert info["state"] == "COMPLETED", info


def test_cadpctl_hosts_a_native_simulator(client, server):
    """cadp::Host (clients/cpp/host.h) through `cadpctl host`: the C++ client serves its
    in-process matrix/penalty as remote/cpp_penalty, and a run trains on it to its end."""
    cadpctl = os.path.join(os.environ.get("CADP_BIN_DIR", os.path.join(ROOT, "build", "bin")),
                           "cadpctl")
    proc = subprocess.Popen([cadpctl, "host", "matrix/penalty", "--name", "remote/cpp_penalty",
                             "--slots", "4", "--address", server.address],
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("hosting matrix/penalty as remote/cpp_penalty (4 slots"), line
        native = client.scenario("matrix/penalty").spec
        hosted = client.scenario("remote/cpp_penalty").spec
        assert hosted == native
        run = client.create_run("vdn", "remote/cpp_penalty", overrides=overrides(t_max=300),
                                start=True)
        info = run.wait(timeout=120)
        assert info["state"] == "COMPLETED", info
        assert proc.poll() is None
    finally:
        proc.kill()
        proc.wait()


def test_a_missed_deadline_pauses_the_run(client):
    fault_case(client, "remote/slow", {"step": lambda env: time.sleep(1.0)},
               "did not answer within the command timeout of 300ms", command_timeout=0.3)


@pytest.mark.parametrize("name,hooks,expected", [
    ("remote/nan", {"obs": lambda env, obs: [np.full(3, np.nan, np.float32)] * 2},
     "observations not finite"),
    ("remote/short", {"obs": lambda env, obs: [o[:2] for o in obs]}, "observations"),
    ("remote/nomask", {"avail": lambda env, avail: [[1, 1, 1], [0, 0, 0]]},
     "agent 1 has no available action"),
])
def test_malformed_replies_pause_the_run(client, name, hooks, expected):
    fault_case(client, name, hooks, expected)


def test_hosting_needs_an_admin_token(fresh_server, tmp_path):
    admin, read = "admin-0123456789abcdef", "read-0123456789abcdef"
    tokens = tmp_path / "tokens"
    tokens.write_text("admin %s\nread %s\n" % (admin, read))
    os.chmod(tokens, 0o600)
    server = fresh_server("--auth_token_file=%s" % tokens)
    with Client(server.address, token=read) as c:
        with pytest.raises(CadpError) as e:
            host(c, "remote/guarded", Coordination)
        assert e.value.code == grpc.StatusCode.PERMISSION_DENIED
    with Client(server.address, token=admin) as c:
        with host(c, "remote/guarded", Coordination):
            assert c.scenario("remote/guarded").spec.n_agents == 2


def test_a_draining_server_ends_host_streams(fresh_server):
    server = fresh_server()
    with Client(server.address, timeout=10) as c:
        h = host(c, "remote/drained", Coordination)
        server.proc.send_signal(signal.SIGTERM)
        with pytest.raises(CadpError) as e:
            h.wait(timeout=30)
        assert e.value.code == grpc.StatusCode.UNAVAILABLE, e.value
        assert "shutting down" in e.value.details
        assert server.proc.wait(timeout=30) == 0
        h.close()


@pytest.mark.learning
def test_a_run_learns_a_python_only_game(client):
    seeds = iter(range(100))
    with host(client, "remote/coordination", lambda: Coordination(seed=next(seeds)), slots=10):
        run = client.create_run("vdn", "remote/coordination", overrides=overrides(
            t_max=1500, **{"evaluation.test_episodes": 4, "runner.parallel_envs": 4}), start=True)
        info = run.wait(timeout=240)
        assert info["state"] == "COMPLETED", info
        # Evaluate (an environment of its own: the 9th slot) and Act on the hosted scenario.
        evaluated = run.evaluate(episodes=8)
        assert evaluated["d"]["episodes"] == 8 and evaluated["d"]["return_mean"] >= 0.9
        with client.create_environments("remote/coordination") as envs:
            batch = envs.reset()
            acted = run.act(envs, step=True)
            target = int(np.argmax(batch.obs[0, 0]))
            assert acted.actions.tolist() == [[target, target]]
            assert acted.batch.reward.tolist() == [1.0]
    tests = [m for m in run.metrics() if "test_return_mean" in m]
    assert len(tests) >= 3, run.metrics()
    # Random play earns 1/3 on average; a learned policy reads the target off the observation.
    assert np.mean([m["test_return_mean"] for m in tests[-2:]]) >= 0.9, tests


WALL_CLOCK = ("env_steps_per_s", "learner_steps_per_s", "wall_time_s", "time")


@pytest.mark.learning
def test_remote_3m_equals_combat_3m(server, client):
    """The same seeded qmix_cadp run on combat/3m and on remote/3m (a host forwarding combat/3m)
    writes the same metrics.jsonl, line for line, but for the wall-clock keys."""
    native = client.scenario("combat/3m").spec
    config = overrides(t_max=400, seed=11, **{"evaluation.test_interval": 200})
    with host(client, "remote/3m", lambda: Forwarded(client, "combat/3m"), slots=4,
              seeded_resets=True, info_keys=native.step_info_keys, win_key=native.win_key):
        # An explicit config for both: presets pick per-map values by scenario name.
        base = client.create_run("qmix_cadp", "combat/3m", overrides=config).config()
        runs = []
        for scenario in ("combat/3m", "remote/3m"):
            r = client.create_run("qmix_cadp", scenario, config=dict(base, scenario=scenario),
                                  start=True)
            info = r.wait(timeout=300)
            assert info["state"] == "COMPLETED", info
            runs.append(r)
    lines = []
    for r in runs:
        path = os.path.join(server.log_path[:-len(".log")], "runs", r.run_id, "metrics.jsonl")
        with open(path) as f:
            lines.append([{k: v for k, v in json.loads(line).items() if k not in WALL_CLOCK}
                          for line in f if line.strip()])
    assert len(lines[0]) >= 3
    assert lines[0] == lines[1]
