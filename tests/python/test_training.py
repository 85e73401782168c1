"""TrainingService and PolicyService end to end: the real server, the Python client, runs that
train, pause, resume, survive SIGKILL, act in both modes, expose attention and export a policy
that runs without the server."""
import json
import signal
import subprocess
import threading
import time

import grpc
import numpy as np
import pytest

from cadp_client import CadpError, Client
from cadp_client.policy import DecentralizedPolicy
from conftest import CADPCTL, ServerProcess, wait_until

# Tiny networks and batches: runs of a few thousand steps finish in about a second.
TINY = {"learner.batch_size": 4, "learner.buffer_size": 64, "agent.hidden_dim": 16,
        "agent.attention_embed_dim": 8, "agent.attention_heads": 2, "mixer.qmix.embed_dim": 8,
        "mixer.qplex.embed_dim": 8,
        "evaluation.test_interval": 1000, "evaluation.test_episodes": 2,
        "log_interval_t_env": 500, "learner.target_update_interval_episodes": 20}


def tiny(**extra):
    out = dict(TINY)
    out.update({k.replace("__", "."): v for k, v in extra.items()})
    return out


def wait_for_run(run, field, at_least, timeout=180):
    """Waits until run.info()[field] >= at_least while the run is RUNNING; fails at once if the
    run stops running first, and after `timeout` seconds otherwise (returns the info)."""
    def reached():
        info = run.info()
        if info[field] >= at_least:
            return info
        assert info["state"] == "RUNNING", "run ended before %s >= %d: %s" % (field, at_least, info)
        return None
    return wait_until(reached, timeout, "%s of %s to reach %d" % (field, run.run_id, at_least))


def expect_code(code, fn, *args, **kwargs):
    with pytest.raises(CadpError) as e:
        fn(*args, **kwargs)
    assert e.value.code == code, e.value
    return e.value


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A server with a finished tiny qmix_cadp run on combat/3m."""
    server = ServerProcess(tmp_path_factory.mktemp("train"))
    client = Client(server.address, timeout=30)
    run = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=2500,
                            pruning__start_t_env=1500), start=True)
    info = run.wait(timeout=300)
    assert info["state"] == "COMPLETED", info
    yield server, client, run
    client.close()
    server.terminate()


def test_presets_are_listed(trained):
    _, client, _ = trained
    names = [p["name"] for p in client.presets()]
    for name in ("qmix_cadp", "vdn_cadp", "qplex_cadp", "qmix", "vdn", "qplex", "iql", "ow_qmix",
                 "cw_qmix", "qtran", "mappo", "mappo_cadp"):
        assert name in names
    qmix_cadp = next(p for p in client.presets() if p["name"] == "qmix_cadp")
    assert qmix_cadp["config"]["agent"]["kind"] == "AGENT_KIND_CADP"


def test_a_short_run_is_watched_to_its_end(trained):
    _, client, run = trained
    events = list(run.watch(from_start=True, timeout=60))  # a finished run's replay ends
    kinds = [e["kind"] for e in events]
    assert "progress" in kinds and "evaluation" in kinds and "checkpoint" in kinds
    assert kinds[-1] == "finished" and events[-1]["state"] == "COMPLETED"
    assert [e for e in events if e["kind"] == "phase_change"][0]["phase"] == "pruning"
    assert [e["sequence"] for e in events] == list(range(len(events)))
    metrics = run.metrics()
    assert metrics and metrics[-1]["t_env"] >= 2500
    assert {"td_loss", "self_confidence", "test_c_battle_won_mean",
            "test_d_battle_won_mean"} <= set().union(*metrics)
    assert run.info()["latest_checkpoint_t_env"] >= 2500
    assert any(r["run_id"] == run.run_id for r in client.runs())


def test_evaluate_both_modes_with_recording(trained):
    _, _, run = trained
    results = run.evaluate(mode="both", episodes=2, record=True)
    assert set(results) == {"c", "d"}
    for r in results.values():
        assert r["episodes"] == 2 and 0 <= r["battle_won_mean"] <= 1
        rec = r["recorded"][0]
        steps = len(rec["actions"]) // 3
        assert len(rec["frames"]) == steps + 1
        assert rec["attention"].shape == (steps, 2, 3, 3)
    d = results["d"]["recorded"][0]["attention"]
    np.testing.assert_array_equal(d, np.broadcast_to(np.eye(3), d.shape))


def test_act_in_both_modes_and_attention(trained):
    _, client, run = trained
    with client.create_environments("combat/3m", seed=5) as envs:
        envs.reset()
        for mode in ("c", "d"):
            r = run.act(envs, mode=mode, q_values=True, attention=True)
            assert r.actions.shape == (1, 3)
            assert r.q_values.shape == (1, 3, 9)
            assert r.attention.shape == (1, 2, 3, 3)
        c = run.attention(envs, mode="c")
        assert c.shape == (1, 2, 3, 3)
        np.testing.assert_allclose(c.sum(-1), 1.0, rtol=1e-5)
        d = run.attention(envs, mode="d")
        np.testing.assert_array_equal(d[0], np.broadcast_to(np.eye(3), (2, 3, 3)))
        # Stepping through Act plays the episode out with valid actions, within 3m's limit.
        limit = envs.spec.episode_limit
        assert limit == 60
        for _ in range(limit):
            if run.act(envs, mode="d", step=True).batch.done[0]:
                break
        else:
            raise AssertionError("the episode did not end within its limit of %d steps" % limit)
        expect_code(grpc.StatusCode.FAILED_PRECONDITION, run.act, envs)  # must reset first


def test_act_selection_strategies_return_their_action_probabilities(trained):
    # Act's action_probs is the distribution the actions were drawn from: one-hot for greedy,
    # epsilon-greedy's mixture, the softmax of the Q-values for sampling; 0 off the mask.
    _, client, run = trained
    with client.create_environments("combat/3m", seed=9) as envs:
        batch = envs.reset()
        avail = batch.avail_actions[0].astype(bool)
        for selection, epsilon in (("greedy", 0.0), ("epsilon_greedy", 0.25), ("sample", 0.0)):
            r = run.act(envs, mode="d", q_values=True, selection=selection, epsilon=epsilon,
                        action_probs=True)
            p, q = r.action_probs[0], r.q_values[0]
            assert p.shape == (3, 9)
            np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-5)
            assert (p[~avail] == 0).all()
            assert avail[np.arange(3), r.actions[0]].all()
            greedy = np.where(avail, q, -np.inf).argmax(-1)
            if selection == "greedy":
                np.testing.assert_array_equal(r.actions[0], greedy)
                np.testing.assert_array_equal(p[np.arange(3), greedy], 1.0)
            elif selection == "epsilon_greedy":
                share = 0.25 / avail.sum(-1)
                np.testing.assert_allclose(p[np.arange(3), greedy], 0.75 + share, rtol=1e-5)
            else:
                soft = np.where(avail, np.exp(q - q.max(-1, keepdims=True)), 0)
                np.testing.assert_allclose(p, soft / soft.sum(-1, keepdims=True), rtol=1e-4,
                                           atol=1e-7)
        expect_code(grpc.StatusCode.INVALID_ARGUMENT, run.act, envs, selection="sample",
                    epsilon=0.1)  # epsilon belongs to epsilon-greedy
        with pytest.raises(ValueError):
            run.act(envs, selection="boltzmann")


def test_the_cli_renders_what_the_trained_policy_does(trained, tmp_path, capsys):
    # python -m cadp_client act ... --out: one greedy episode with its frames as a GIF.
    from cadp_client.__main__ import main
    server, _, run = trained
    out = tmp_path / "episode.gif"
    assert main(["--address", server.address, "act", run.run_id, "--scenario", "combat/3m",
                 "--seed", "3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    steps = printed.count("\nstep ") + printed.startswith("step ")
    assert "wrote %s: %d frames" % (out, steps + 1) in printed
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def q_trajectory(run, session, obs_seq, mode):
    out = []
    for t, obs in enumerate(obs_seq):
        r = run.act_session(session, obs[None], reset=(t == 0), mode=mode, q_values=True)
        out.append(r.q_values[0])
    run.close_session(session)
    return np.stack(out)


def test_decentralized_q_of_agent_i_ignores_agent_j(trained):
    _, _, run = trained
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(12, 3, 30)).astype(np.float32)
    perturbed = obs.copy()
    perturbed[:, 2] = rng.uniform(-1, 1, size=(12, 30))  # agent j = 2 sees something else
    d_a = q_trajectory(run, "dec-a", obs, "d")
    d_b = q_trajectory(run, "dec-b", perturbed, "d")
    np.testing.assert_array_equal(d_a[:, :2], d_b[:, :2])  # agents 0 and 1: bit-identical
    assert not np.array_equal(d_a[:, 2], d_b[:, 2])
    c_a = q_trajectory(run, "cen-a", obs, "c")
    c_b = q_trajectory(run, "cen-b", perturbed, "c")
    assert not np.array_equal(c_a[:, 0], c_b[:, 0])  # advice carries agent 2's observation


def test_exported_policy_matches_the_server(trained, tmp_path):
    _, _, run = trained
    path = run.export(str(tmp_path / "policy.npz"))
    policy = DecentralizedPolicy(path)
    assert policy.layout["agent_kind"] == "cadp" and policy.n_agents == 3
    assert "att.toqueries.weight" not in policy.tensors
    rng = np.random.default_rng(1)
    obs_seq = rng.uniform(-1, 1, size=(8, 3, 30)).astype(np.float32)
    policy.reset(1)
    for t, obs in enumerate(obs_seq):
        served = run.act_session("export-check", obs[None], reset=(t == 0), q_values=True)
        q = policy.q_values(obs[None])
        np.testing.assert_allclose(q, served.q_values, rtol=1e-4, atol=1e-5)
        policy.last_actions = served.actions.astype(np.int64)
    # The decentralization holds for the numpy forward too.
    a, b = DecentralizedPolicy(path), DecentralizedPolicy(path)
    perturbed = obs_seq.copy()
    perturbed[:, 0] += 1.0
    for t in range(len(obs_seq)):
        qa, qb = a.q_values(obs_seq[t]), b.q_values(perturbed[t])
        np.testing.assert_array_equal(qa[0, 1:], qb[0, 1:])


# Issue 14: the other value-decomposition baselines run through the same service: each trains,
# logs its own loss terms by name, acts and exports its per-agent Q network (what executes).
LOSS_TERMS = {"ow_qmix": {"loss", "qmix_loss", "central_loss", "weight_mean"},
              "cw_qmix": {"loss", "qmix_loss", "central_loss", "weight_mean"},
              "qtran": {"loss", "td_loss", "opt_loss", "nopt_loss", "v_mean"}}


@pytest.mark.parametrize("preset", sorted(LOSS_TERMS))
def test_weighted_qmix_and_qtran_train_act_and_export(trained, preset, tmp_path):
    _, client, _ = trained
    overrides = tiny(t_max=1500, learner__wqmix__central_embed_dim=16,
                     learner__wqmix__central_hidden_dim=8, learner__qtran__embed_dim=8)
    if preset == "qtran":
        overrides = {k: v for k, v in overrides.items() if not k.startswith("learner.wqmix.")}
    else:
        overrides = {k: v for k, v in overrides.items() if not k.startswith("learner.qtran.")}
    run = client.create_run(preset, "combat/3m", overrides=overrides, start=True)
    info = run.wait(timeout=300)
    assert info["state"] == "COMPLETED", info
    config = run.config()
    assert config["learner"]["name"] == ("qtran_learner" if preset == "qtran" else "max_q_learner")
    section = "qtran" if preset == "qtran" else "wqmix"
    assert section in config["learner"] and len(config["learner"]) > 1
    metrics = run.metrics()
    keys = set().union(*metrics)
    assert LOSS_TERMS[preset] <= keys, keys
    assert "test_battle_won_mean" in keys and "pruning_loss" not in keys
    with client.create_environments("combat/3m", seed=5) as envs:
        envs.reset()
        r = run.act(envs, mode="d", q_values=True)
        assert r.actions.shape == (1, 3) and r.q_values.shape == (1, 3, 9)
    path = run.export(str(tmp_path / ("%s.npz" % preset)))
    policy = DecentralizedPolicy(path)
    assert policy.layout["agent_kind"] == "rnn" and policy.n_agents == 3
    obs = np.random.default_rng(2).uniform(-1, 1, size=(1, 3, 30)).astype(np.float32)
    policy.reset(1)
    served = run.act_session("export-" + preset, obs, reset=True, q_values=True)
    np.testing.assert_allclose(policy.q_values(obs), served.q_values, rtol=1e-4, atol=1e-5)


# Issue 13: MAPPO and CADP-MAPPO run through the same service: each trains on rollouts, logs
# on-policy's metrics by name, acts with action probabilities (sampling by default) and exports
# its actor, whose numpy forward gives the served logits.
@pytest.mark.parametrize("preset", ["mappo", "mappo_cadp"])
def test_mappo_trains_acts_and_exports(trained, preset, tmp_path):
    _, client, _ = trained
    overrides = {"agent.hidden_dim": 16, "agent.attention_embed_dim": 8,
                 "agent.attention_heads": 2, "runner.parallel_envs": 2,
                 "learner.ppo.rollout_length": 100, "learner.ppo.epochs": 2, "t_max": 1600,
                 "pruning.start_t_env": 800, "evaluation.test_interval": 800,
                 "evaluation.test_episodes": 2, "log_interval_t_env": 200}
    run = client.create_run(preset, "combat/3m", overrides=overrides, start=True)
    info = run.wait(timeout=300)
    assert info["state"] == "COMPLETED", info
    config = run.config()
    assert config["learner"]["name"] == "mappo"
    assert config["agent"]["architecture"] == "AGENT_ARCHITECTURE_MAPPO"
    keys = set().union(*run.metrics())
    assert {"policy_loss", "value_loss", "entropy", "ratio", "approx_kl", "clip_fraction",
            "actor_grad_norm", "critic_grad_norm"} <= keys, keys
    cadp = preset == "mappo_cadp"
    assert ("self_confidence" in keys) == cadp
    assert ("test_d_battle_won_mean" in keys) == cadp
    with client.create_environments("combat/3m", seed=5) as envs:
        envs.reset()
        r = run.act(envs, mode="d", action_probs=True)
        assert r.actions.shape == (1, 3) and r.action_probs.shape == (1, 3, 9)
        np.testing.assert_allclose(r.action_probs.sum(-1), 1.0, rtol=1e-5)
        if cadp:
            attention = run.act(envs, mode="c", attention=True).attention
            assert attention.shape == (1, 2, 3, 3)
    path = run.export(str(tmp_path / ("%s.npz" % preset)))
    policy = DecentralizedPolicy(path)
    assert policy.layout["architecture"] == "mappo" and policy.layout["recurrent"]
    assert "act.action_out.linear.weight" in policy.tensors
    assert "att.toqueries.weight" not in policy.tensors
    obs_seq = np.random.default_rng(3).uniform(-1, 1, size=(6, 3, 30)).astype(np.float32)
    policy.reset(1)
    for t, obs in enumerate(obs_seq):
        # The served policy's distribution (every action available) against the numpy logits'.
        served = run.act_session("export-" + preset, obs[None], reset=(t == 0),
                                 selection="sample", action_probs=True)
        logits = policy.q_values(obs[None])
        probs = np.exp(logits - logits.max(-1, keepdims=True))
        probs /= probs.sum(-1, keepdims=True)
        np.testing.assert_allclose(probs, served.action_probs, rtol=1e-4, atol=1e-6)
        policy.last_actions = served.actions.astype(np.int64)
    # The C++ DecentralizedPolicy (cadpctl policy-q, no server) runs the same file to the same
    # logits, with its own greedy choices as the last actions.
    record = {"steps": [{"observations": o.ravel().tolist(), "avail_actions": [1] * 27}
                        for o in obs_seq]}
    forward = subprocess.run([CADPCTL, "policy-q", path], input=json.dumps(record),
                             capture_output=True, text=True, timeout=60)
    assert forward.returncode == 0, forward.stderr
    local = json.loads(forward.stdout)
    numpy_policy = DecentralizedPolicy(path)
    for t, obs in enumerate(obs_seq):
        logits = numpy_policy.q_values(obs[None])
        np.testing.assert_allclose(np.array(local["q_values"][t]).reshape(logits.shape), logits,
                                   rtol=1e-4, atol=1e-5)
        numpy_policy.last_actions = np.array(local["actions"][t], np.int64).reshape(1, 3)


def test_a_shortened_run_gets_the_preset_schedule_in_proportion(trained):
    """CreateRun resolves a shortened t_max as cadp-train does (issue 10): the preset's T and
    epsilon anneal (3m: 150k and 50k of 400k) scale to the run's budget unless they are set; a
    value the caller sets is kept, whether in overrides or in the partial config."""
    _, client, _ = trained
    scaled = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=4000)).config()
    assert int(scaled["pruning"]["start_t_env"]) == 1500
    assert int(scaled["exploration"]["epsilon_anneal_t_env"]) == 500
    kept = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(
        t_max=4000, pruning__start_t_env=3000), config={"exploration": {
            "epsilon_anneal_t_env": 2000}}).config()
    assert int(kept["pruning"]["start_t_env"]) == 3000
    assert int(kept["exploration"]["epsilon_anneal_t_env"]) == 2000
    whole = client.create_run("qmix_cadp", "combat/3m", overrides=tiny()).config()
    assert int(whole["pruning"]["start_t_env"]) == 150000


def test_pause_resume_set_phase_stop(trained):
    _, client, _ = trained
    run = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=10 ** 7), start=True)
    info = run.set_phase("pruning")
    assert info["phase"] == "pruning" and info["phase_manual"]
    assert run.pause()["state"] == "PAUSED"
    paused_at = run.info()["t_env"]
    assert run.info()["latest_checkpoint_t_env"] == paused_at
    assert run.resume()["state"] == "RUNNING"
    assert run.stop()["state"] == "STOPPED"
    assert run.info()["phase"] == "pruning"
    run.delete()
    expect_code(grpc.StatusCode.NOT_FOUND, run.info)


def test_bad_inputs_get_their_codes(trained):
    _, client, run = trained
    expect_code(grpc.StatusCode.NOT_FOUND, client.create_run, "qmix_nope", "combat/3m")
    err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, client.create_run, "qmix_cadp",
                      "combat/3m", overrides={"agent.hiden_dim": 3})
    assert "agent.hiden_dim" in err.details
    err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, client.create_run, "qmix_cadp",
                      "combat/3m", overrides={"learner.gamma": 7})
    assert "learner.gamma" in err.details
    expect_code(grpc.StatusCode.NOT_FOUND, client.create_run, "qmix_cadp", "combat/nope")
    expect_code(grpc.StatusCode.NOT_FOUND, client.run, "run-999")
    expect_code(grpc.StatusCode.INVALID_ARGUMENT, run.act_session, "bad", np.zeros((1, 3, 29)),
                reset=True)
    expect_code(grpc.StatusCode.NOT_FOUND, run.act_session, "never-started", np.zeros((1, 3, 30)))
    fresh = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=1000))
    expect_code(grpc.StatusCode.FAILED_PRECONDITION, fresh.act_session, "s", np.zeros((1, 3, 30)),
                reset=True)  # a run without trained weights
    expect_code(grpc.StatusCode.FAILED_PRECONDITION, fresh.pause)
    with client.create_environments("matrix/penalty") as envs:
        envs.reset()
        expect_code(grpc.StatusCode.INVALID_ARGUMENT, run.act, envs)  # another scenario
    rnn = client.create_run("qmix", "combat/3m", overrides=tiny(t_max=800), start=True)
    assert rnn.wait(timeout=120)["state"] == "COMPLETED"
    # The run has weights (decentralized acting works), so the refusal below is about the mode:
    # an RNN agent has no centralized advice.
    rnn.act_session("s", np.zeros((1, 3, 30)), reset=True, mode="d")
    expect_code(grpc.StatusCode.FAILED_PRECONDITION, rnn.act_session, "s", np.zeros((1, 3, 30)),
                reset=True, mode="c")
    expect_code(grpc.StatusCode.FAILED_PRECONDITION, rnn.set_phase, "pruning")


def test_oversized_runs_are_refused_and_the_server_lives(fresh_server):
    """Sizes past their bounds are INVALID_ARGUMENT (hidden_dim 100000 once ended the server with
    std::bad_alloc); a run whose estimated memory exceeds --max_run_memory_mb is
    RESOURCE_EXHAUSTED, before anything is allocated and without a trace in ListRuns."""
    s = fresh_server("--max_run_memory_mb=200")
    with Client(s.address, timeout=30) as c:
        err = expect_code(grpc.StatusCode.INVALID_ARGUMENT, c.create_run, "iql", "combat/corridor",
                          overrides={"agent.hidden_dim": 100000})
        assert "agent.hidden_dim" in err.details and "at most 4096" in err.details
        # 5m_vs_6m's preset keeps 5000 episodes: about 534 MiB of replay.
        err = expect_code(grpc.StatusCode.RESOURCE_EXHAUSTED, c.create_run, "qmix_cadp",
                          "combat/5m_vs_6m")
        assert "replay buffer" in err.details and "--max_run_memory_mb" in err.details
        assert c.runs() == []
        run = c.create_run("qmix_cadp", "combat/5m_vs_6m",
                           overrides=tiny(t_max=300), start=True)
        assert run.wait(timeout=120)["state"] == "COMPLETED"
        assert c.health() == "SERVING"


def trained_vdn_cadp(c):
    """A short, completed vdn_cadp run on combat/3m (observations [B, 3, 30])."""
    run = c.create_run("vdn_cadp", "combat/3m", overrides=tiny(t_max=800), start=True)
    assert run.wait(timeout=120)["state"] == "COMPLETED"
    return run


def test_sessions_live_while_used_and_expire_when_idle(fresh_server):
    """A session used at least once per --session_ttl_s outlives the TTL; one idle for longer
    expires. Both halves are decided by measured times, not by how fast the CPU is: the server's
    idle time before a call is at most the time from the previous call's start to this call's end,
    and at least the time from the previous call's end to this call's start."""
    ttl = 2.0
    s = fresh_server("--session_ttl_s=%g" % ttl)
    obs = np.zeros((1, 3, 30))
    with Client(s.address, timeout=30) as c:
        run = trained_vdn_cadp(c)
        gaps = []
        for attempt in range(5):
            session = "kept-%d" % attempt
            sent = time.monotonic()
            run.act_session(session, obs, reset=True)
            created, gaps = sent, []
            try:
                while time.monotonic() - created < 1.5 * ttl:  # used past its TTL
                    time.sleep(ttl / 4)
                    previous, sent = sent, time.monotonic()
                    try:
                        run.act_session(session, obs)
                    finally:
                        gaps.append(time.monotonic() - previous)
                break
            except CadpError as e:
                # Expired: a bug if the idle time was surely under the TTL; if not (a starved
                # CPU), nothing was shown, so try again.
                assert e.code == grpc.StatusCode.NOT_FOUND, e
                assert gaps[-1] > 0.9 * ttl, "session expired after at most %.2f s idle (%s)" % (
                    gaps[-1], e)
        else:
            raise AssertionError("no attempt kept its calls within the %g s TTL; gaps %s" % (
                ttl, gaps))
        idle_from = time.monotonic()
        run.act_session("other", obs, reset=True)  # other sessions' calls do not keep it alive
        time.sleep(max(0.0, 2 * ttl - (time.monotonic() - idle_from)))
        err = expect_code(grpc.StatusCode.NOT_FOUND, run.act_session, session, obs)
        assert "expired" in err.details
        run.act_session(session, obs, reset=True)  # a reset starts it again


def test_sessions_are_limited(fresh_server):
    s = fresh_server("--max_sessions=2")
    with Client(s.address, timeout=30) as c:
        run = trained_vdn_cadp(c)
        run.act_session("a", np.zeros((1, 3, 30)), reset=True)
        run.act_session("b", np.zeros((1, 3, 30)), reset=True)
        err = expect_code(grpc.StatusCode.RESOURCE_EXHAUSTED, run.act_session, "c",
                          np.zeros((1, 3, 30)), reset=True)
        assert "--max_sessions=2" in err.details
        run.act_session("a", np.zeros((1, 3, 30)))  # open sessions go on
        run.close_session("a")
        run.act_session("c", np.zeros((1, 3, 30)), reset=True)


def test_two_clients_watch_and_act_on_one_run(trained):
    server, client, _ = trained
    run = client.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=4000), start=True)
    seen, errors = [], []

    def watch():
        try:
            with Client(server.address, timeout=30) as other:
                seen.extend(e["kind"] for e in other.run(run.run_id).watch(timeout=120))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    watcher = threading.Thread(target=watch)
    watcher.start()
    with Client(server.address, timeout=30) as actor:
        mine = actor.run(run.run_id)
        wait_for_run(mine, "t_env", 300)  # until the run has weights
        for _ in range(20):
            r = mine.act_session("concurrent", np.zeros((2, 3, 30)), reset=True, mode="c")
            assert r.actions.shape == (2, 3)
    watcher.join(timeout=120)
    assert not watcher.is_alive(), "the watch did not end within 120 s: %s" % seen[-5:]
    assert not errors and seen and seen[-1] == "finished"


def test_sigkill_mid_run_then_restart_continues_from_the_checkpoint(tmp_path):
    data = tmp_path / "data"
    first = ServerProcess(data)
    with Client(first.address, timeout=30) as c:
        run = c.create_run("qmix_cadp", "combat/3m", overrides=tiny(
            t_max=10 ** 7, checkpoint__interval_t_env=400), start=True)
        wait_for_run(run, "latest_checkpoint_t_env", 800)
        run_id = run.run_id
    first.proc.send_signal(signal.SIGKILL)
    first.proc.wait(timeout=10)
    second = ServerProcess(data)
    try:
        with Client(second.address, timeout=30) as c:
            info = c.run(run_id).info()
            assert info["state"] == "PAUSED"
            assert info["t_env"] == info["latest_checkpoint_t_env"] >= 800
            assert all(m["t_env"] <= info["t_env"] for m in c.run(run_id).metrics())
            restored_at = info["t_env"]
            run = c.run(run_id)
            run.resume()
            wait_for_run(run, "t_env", restored_at + 500)
            assert run.stop()["state"] == "STOPPED"
            # WatchRun from the start replays the first server's events too (events.jsonl).
            events = list(run.watch(from_start=True, timeout=60))
            assert [e["sequence"] for e in events] == list(range(len(events)))
            saved = [e["checkpoint_t_env"] for e in events if e["kind"] == "checkpoint"]
            # The first server's checkpoints (up to the one restored), then the second's.
            assert restored_at in saved and min(saved) < restored_at < max(saved)
            assert events[-1]["kind"] == "finished"
    finally:
        second.terminate()


def test_sigterm_checkpoints_and_pauses_running_runs(tmp_path):
    data = tmp_path / "data"
    first = ServerProcess(data)
    with Client(first.address, timeout=30) as c:
        run = c.create_run("qmix_cadp", "combat/3m", overrides=tiny(t_max=10 ** 7), start=True)
        wait_for_run(run, "t_env", 300)
        run_id = run.run_id
    assert first.terminate() == 0
    second = ServerProcess(data)
    try:
        with Client(second.address, timeout=30) as c:
            info = c.run(run_id).info()
            assert info["state"] == "PAUSED"
            assert info["latest_checkpoint_t_env"] == info["t_env"] >= 300
    finally:
        second.terminate()


def test_every_run_config_field_reaches_the_engine(trained):
    """Each field of cadp.v1.RunConfig (and of its parts) has an engine counterpart: the presets'
    configs, written by the engine, set every one of them (a mixer's section in the presets that
    use that mixer). Deprecated fields are read but never written."""
    from cadp_client import _proto as pb
    _, client, _ = trained
    configs = [p["config"] for p in client.presets()]

    def check(descriptor, values_list, path):
        for field in descriptor.fields:
            if field.name in ("scenario", "env_options") or field.GetOptions().deprecated:
                continue  # presets fix no scenario; options are a free map
            present = [v[field.name] for v in values_list if field.name in v]
            assert present, "%s%s is not filled by the engine" % (path, field.name)
            if field.message_type is not None:
                check(field.message_type, present, path + field.name + ".")

    check(pb.training_pb2.RunConfig.DESCRIPTOR, configs, "")
    deprecated = [f.name for f in pb.training_pb2.MixerConfig.DESCRIPTOR.fields
                  if f.GetOptions().deprecated]
    assert "kind" in deprecated and "qplex_num_kernel" in deprecated
    assert not any(name in c["mixer"] for c in configs for name in deprecated)
