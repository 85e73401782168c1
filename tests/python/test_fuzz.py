"""Seeded fuzzing of the whole API against a real server: near-valid requests (known ids, wrong
shapes, dtypes, sizes, ids and values, extreme run configs) from four threads at once. Every
answer must be OK or a deliberate error code; the server must stay up, and its run files must stay
whole (status.json parses, events.jsonl is a contiguous sequence). This is how a torn status.json
(two writers of one temporary file), a SaveCheckpoint DEADLINE_EXCEEDED after a pause,
std::bad_alloc ending the server on agent.hidden_dim 100000, a hang (concurrent RestoreRun calls
joining one thread) and, under the sanitizer build (CADP_BIN_DIR=build-asan/bin), a signed
overflow counting a tensor's elements were found.

Every call has one generous deadline (DEADLINE_S), and a DEADLINE_EXCEEDED is judged by when it
came: well before that deadline the server chose it (a bug: it gave up on its own work); at the
deadline the call hung (a bug: nothing legitimate here takes a fraction of it, even with ctest and
pytest sharing two cores)."""
import json
import os
import random
import struct
import threading
import time

import grpc
import pytest

from cadp_client import _proto as pb
from conftest import ServerProcess

T, E, P = pb.training_pb2, pb.environment_pb2, pb.policy_pb2
# Codes that mean a bug: the server failed, crashed or lost data, whatever the input.
BUG_CODES = {"UNKNOWN", "INTERNAL", "UNAVAILABLE", "DATA_LOSS"}
# The deadline of every call. The slowest answers (PauseRun, SaveCheckpoint: they wait for an
# iteration boundary) took 0.33 s; 500 times that, and past the server's own 120 s wait for a
# boundary, no answer is a hang, however loaded the machine.
DEADLINE_S = 180.0
# A DEADLINE_EXCEEDED that came this much before the deadline was the server's own choice.
SERVER_CHOSE_BEFORE_S = 10.0
TINY = {"t_max": "600", "learner.batch_size": "4", "learner.buffer_size": "16",
        "agent.hidden_dim": "8", "agent.attention_embed_dim": "4", "mixer.qmix.embed_dim": "4",
        "mixer.qplex.embed_dim": "4",
        "evaluation.test_episodes": "1", "evaluation.test_interval": "300"}
CONFIG_PATHS = ["agent.attention_heads", "agent.hidden_dim", "checkpoint.keep",
                "evaluation.test_episodes", "learner.batch_size", "learner.buffer_size",
                "learner.td_lambda", "mixer.qmix.embed_dim", "mixer.qplex.num_kernel",
                "runner.parallel_envs", "log_interval_t_env", "env_options.episode_limit",
                "env_options.sight_range", "learner.lr", "pruning.alpha",
                "learner.wqmix.alpha", "learner.wqmix.central_embed_dim",
                "learner.qtran.lambda_nopt", "learner.qtran.embed_dim"]
CONFIG_VALUES = ["0", "-1", "1", "3", "100000", "2000000000", "9223372036854775807", "1e300",
                 "nan", "inf", "", "abc"]


def bug_of(code, elapsed, deadline):
    """What is wrong with an answer `code` that took `elapsed` s under `deadline`, or None."""
    if code in BUG_CODES:
        return code
    if code == "DEADLINE_EXCEEDED":
        if elapsed < deadline - SERVER_CHOSE_BEFORE_S:
            return "DEADLINE_EXCEEDED chosen by the server after %.3g s of a %g s deadline" % (
                elapsed, deadline)
        return "hang: no answer within the %g s deadline" % deadline
    return None


def test_deadline_exceeded_is_judged_by_when_it_came():
    assert bug_of("OK", 1.0, 180) is None and bug_of("INVALID_ARGUMENT", 179.0, 180) is None
    assert bug_of("INTERNAL", 0.01, 180) == "INTERNAL"
    assert "chosen by the server" in bug_of("DEADLINE_EXCEEDED", 0.01, 180)
    assert "chosen by the server" in bug_of("DEADLINE_EXCEEDED", 120.0, 180)
    assert "hang" in bug_of("DEADLINE_EXCEEDED", 180.001, 180)
    assert "hang" in bug_of("DEADLINE_EXCEEDED", 179.0, 180)  # clocks differ a little


class CallFailed(Exception):
    """A call's non-OK answer, with how long it took."""

    def __init__(self, method, code, details, elapsed):
        super().__init__(method, code, details, elapsed)
        self.method, self.code, self.details, self.elapsed = method, code, details, elapsed


class Fuzzer:
    def __init__(self, address, seed, deadline=DEADLINE_S):
        self.rng = random.Random(seed)
        self.deadline = deadline
        self.channel = grpc.insecure_channel(address)
        self.env = pb.environment_pb2_grpc.EnvironmentServiceStub(self.channel)
        self.policy = pb.policy_pb2_grpc.PolicyServiceStub(self.channel)
        self.training = pb.training_pb2_grpc.TrainingServiceStub(self.channel)
        self.runs, self.envs = [], {}
        self.codes, self.bugs = {}, []
        self.slowest = {}  # method: the longest any answer of it took, in s
        self.lock = threading.Lock()

    def call(self, stub, method, request):
        """stub.method(request) under the deadline; a non-OK answer raises CallFailed."""
        start = time.monotonic()
        try:
            return getattr(stub, method)(request, timeout=self.deadline)
        except grpc.RpcError as e:
            raise CallFailed(method, e.code().name, e.details(), time.monotonic() - start) from None
        finally:
            elapsed = time.monotonic() - start
            with self.lock:
                self.slowest[method] = max(self.slowest.get(method, 0.0), elapsed)

    def setup(self):
        for preset, scenario in (("qmix_cadp", "combat/3m"), ("qmix", "combat/3m"),
                                 ("vdn_cadp", "matrix/penalty"), ("qplex_cadp", "combat/MMM")):
            r = self.call(self.training, "CreateRun", T.CreateRunRequest(
                preset=preset, overrides=dict(TINY, scenario=scenario), start=True))
            self.runs.append((r.run.run_id, r.run.spec))
        for scenario in ("combat/3m", "matrix/penalty", "combat/MMM"):
            r = self.call(self.env, "CreateEnvironments", E.CreateEnvironmentsRequest(
                scenario=scenario, count=2, seed=1, record_frames=True))
            self.envs[scenario] = (list(r.env_ids), r.spec)

    def tensor(self, shape, dtype):
        rng = self.rng
        t = pb.tensor_pb2.Tensor(dtype=dtype if rng.random() < 0.8 else rng.choice([0, 1, 2, 3, 7]))
        shape = list(shape)
        r = rng.random()
        if r < 0.15:
            shape = [rng.choice([-1, 0, 1, 2, 2 ** 31, 2 ** 40]) for _ in range(rng.randrange(5))]
        elif r < 0.3:
            i = rng.randrange(len(shape))
            shape[i] += rng.choice([-1, 1, -shape[i], 1000])
        t.shape.extend(shape)
        count = 1
        for s in shape:
            count *= max(s, 0)
        count = min(count, 10 ** 5) + (rng.choice([-1, 1]) if rng.random() < 0.2 else 0)
        count = max(count, 0)
        r = rng.random()
        if r < 0.6 and t.dtype in (2, 3):
            t.data = bytes(rng.choice([0, 1, 2, 255]) for _ in range(count * (1 if t.dtype == 3 else 4)))
        elif r < 0.6:
            t.data = struct.pack("<%df" % count, *[rng.choice([0.0, 1.0, 1e38, float("nan")])
                                                   for _ in range(count)])
        elif r < 0.8:
            t.float_values.values.extend([rng.choice([0.0, 1.0, float("nan")]) for _ in range(count)])
        else:
            t.int32_values.values.extend([rng.choice([0, 1, -1, 2 ** 31 - 1]) for _ in range(count)])
        return t

    def request(self):
        rng = self.rng
        scenario = rng.choice(sorted(self.envs))
        ids, spec = self.envs[scenario]
        pick = rng.sample(ids, rng.choice([1, len(ids)])) if rng.random() < 0.9 else [
            rng.choice(["env-999", ""])]
        run_id, run_spec = rng.choice(self.runs) if rng.random() < 0.95 else ("run-404", spec)
        enc = rng.choice([0, 1, 2, 9])
        kind = rng.choice(["step", "reset", "act", "session", "attention", "frames", "stats",
                           "evaluate", "export", "checkpoint", "restore", "metrics", "phase",
                           "pause", "resume", "create_run"])
        if kind == "step":
            k = max(len(pick) * spec.n_agents + rng.choice([0, 0, 0, 1, -1]), 0)
            actions = [rng.choice([0, 1, 2, 4, 6, spec.n_actions - 1, spec.n_actions, -1])
                       for _ in range(k)]
            return self.call(self.env, "StepEnvironments", E.StepEnvironmentsRequest(
                env_ids=pick, actions=actions, encoding=enc))
        if kind == "reset":
            seeds = [rng.choice([0, 1, 2 ** 63]) for _ in range(rng.choice([0, len(pick), 3]))]
            return self.call(self.env, "ResetEnvironments", E.ResetEnvironmentsRequest(
                env_ids=pick, seeds=seeds, encoding=enc))
        if kind == "frames":
            return self.call(self.env, "GetFrames", E.GetFramesRequest(env_id=pick[0]))
        if kind == "stats":
            return self.call(self.env, "GetEnvironmentStats",
                             E.GetEnvironmentStatsRequest(env_ids=pick))
        if kind == "act":
            return self.call(self.policy, "Act", P.ActRequest(
                run_id=run_id, mode=rng.choice([0, 1, 2, 5]), env_ids=pick,
                epsilon=rng.choice([0, 0.5, 1, -1, 2, float("nan")]),
                step_environments=rng.random() < 0.5, return_q_values=rng.random() < 0.5,
                return_attention=rng.random() < 0.5, encoding=enc))
        if kind == "attention":
            return self.call(self.policy, "GetAttention", P.GetAttentionRequest(
                run_id=run_id, mode=rng.choice([0, 1, 2, 5]), env_ids=pick, encoding=enc))
        if kind == "session":
            b = rng.choice([1, 2, 3])
            req = P.ActRequest(run_id=run_id, mode=rng.choice([0, 1, 2]),
                               session_id=rng.choice(["s1", "s2", ""]), reset=rng.random() < 0.5,
                               return_q_values=rng.random() < 0.5,
                               return_attention=rng.random() < 0.5, encoding=enc)
            req.observations.CopyFrom(self.tensor([b, run_spec.n_agents, run_spec.obs_size], 1))
            if rng.random() < 0.5:
                req.avail_actions.CopyFrom(self.tensor(
                    [b, run_spec.n_agents, run_spec.n_actions], rng.choice([2, 3])))
            if rng.random() < 0.2:
                req.env_ids.extend(pick)
            return self.call(self.policy, "Act", req)
        if kind == "evaluate":
            return self.call(self.training, "Evaluate", T.EvaluateRequest(
                run_id=run_id, episodes=rng.choice([0, 1, 2, -1]), record=rng.random() < 0.3))
        if kind == "export":
            return self.call(self.policy, "ExportPolicy", P.ExportPolicyRequest(run_id=run_id))
        if kind == "checkpoint":
            return self.call(self.training, "SaveCheckpoint",
                             T.SaveCheckpointRequest(run_id=run_id))
        if kind == "restore":
            return self.call(self.training, "RestoreRun", T.RestoreRunRequest(
                run_id=run_id, t_env=rng.choice([0, 1, 300, -5])))
        if kind == "metrics":
            return self.call(self.training, "GetMetrics", T.GetMetricsRequest(
                run_id=run_id, since_t_env=rng.choice([0, -1, 2 ** 62]),
                limit=rng.choice([0, 1, -1])))
        if kind == "phase":
            return self.call(self.training, "SetPhase", T.SetPhaseRequest(
                run_id=run_id, phase=rng.choice([0, 1, 2, 7])))
        if kind == "pause":
            return self.call(self.training, "PauseRun", T.PauseRunRequest(run_id=run_id))
        if kind == "resume":
            return self.call(self.training, "ResumeRun", T.ResumeRunRequest(run_id=run_id))
        overrides = dict(TINY)
        for _ in range(rng.choice([1, 2])):
            overrides[rng.choice(CONFIG_PATHS)] = rng.choice(CONFIG_VALUES)
        req = T.CreateRunRequest(preset=rng.choice(["qmix_cadp", "qplex_cadp", "iql", "vdn",
                                                    "cw_qmix", "qtran"]),
                                 overrides=overrides)
        req.config.scenario = rng.choice(["combat/3m", "combat/corridor", "matrix/penalty"])
        created = self.call(self.training, "CreateRun", req)
        return self.call(self.training, "DeleteRun",
                         T.DeleteRunRequest(run_id=created.run.run_id))

    def work(self, count):
        for _ in range(count):
            try:
                self.request()
                code = "OK"
            except CallFailed as e:
                code = e.code
                bug = bug_of(e.code, e.elapsed, self.deadline)
                if bug:
                    with self.lock:
                        self.bugs.append((e.method, bug, e.details))
            with self.lock:
                self.codes[code] = self.codes.get(code, 0) + 1
            if code == "UNAVAILABLE":
                return


# Seed 6 hung the server (two RestoreRun calls joined one worker thread) before the fix.
@pytest.mark.parametrize("seed", [6, 7, 8])
def test_fuzzed_requests_get_deliberate_answers_and_files_stay_whole(tmp_path, seed):
    data = tmp_path / "data"
    server = ServerProcess(data)
    try:
        fuzzer = Fuzzer(server.address, seed=seed)
        fuzzer.setup()
        threads = [threading.Thread(target=fuzzer.work, args=(400,), daemon=True)
                   for _ in range(4)]
        for t in threads:
            t.start()
        # 400 calls a thread take well under a minute; a hung call ends at its deadline.
        end = time.monotonic() + 2 * DEADLINE_S
        for t in threads:
            t.join(timeout=max(0.0, end - time.monotonic()))
        assert not any(t.is_alive() for t in threads), (
            "the fuzzing threads did not finish in %.0f s; slowest answers %s" % (
                2 * DEADLINE_S, fuzzer.slowest))
        assert not fuzzer.bugs, fuzzer.bugs[:10]
        assert server.alive()
        # Every kind of answer came up: the requests reached the handlers' checks.
        assert {"OK", "INVALID_ARGUMENT", "NOT_FOUND", "FAILED_PRECONDITION"} <= set(fuzzer.codes)
        fuzzer.channel.close()
    finally:
        assert server.terminate() == 0
    runs = data / "runs"
    for run_dir in sorted(os.listdir(runs)):
        status = json.loads((runs / run_dir / "status.json").read_text())
        assert status["run_id"] == run_dir
        events = [json.loads(line) for line in (runs / run_dir / "events.jsonl").read_text()
                  .splitlines()]
        assert [e["sequence"] for e in events] == list(range(len(events)))
        assert not [f for f in os.listdir(runs / run_dir) if ".tmp" in f]
