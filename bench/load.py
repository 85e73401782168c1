#!/usr/bin/env python3
"""Load: N concurrent clients (default 64) for D seconds (default 60) against one cadp-server on
127.0.0.1, with a training run in the background. Reports requests/s, p50/p99 per RPC, errors by
status code, and the server's peak RSS and thread count and its RSS at D/2 and D (from /proc);
exits 1 when one of issue 16's conditions fails.

    /usr/bin/python3 bench/load.py                                   # build/bin, 64 clients, 60 s
    /usr/bin/python3 bench/load.py --bin_dir /work/main/build/bin --clients 8 --duration 10 \
        --json load.json

The script starts the server itself (BIN_DIR/cadp-server, port 0, a temporary data dir, SIGTERM at
the end: it must exit 0), creates the background run (qmix_cadp on combat/3m, small networks, one
learner thread, a checkpoint every 5000 steps) and waits until it has weights and a full replay
buffer. Then the clients, one thread and one channel each, in roles by index (of every 8: 2 step,
2 act on environments, 2 act on sessions, 1 watches, 1 reads metrics; the first client probes
limits instead of stepping):

- step: 2 combat/3m environments of its own, StepEnvironments with random available actions,
  ResetEnvironments when an episode ends;
- act_env: 2 environments, Act(env_ids, step_environments) with the run's weights, centralized
  and decentralized in turn;
- act_session: a session of its own: Act(session_id, observations, avail_actions) on the
  observations of its own 2 environments, which it steps with the actions it got (so every action
  the policy picks must be legal there);
- watch: WatchRun streams of the training run (from the start, or from now, in turn), each
  cancelled after 1-3 s; their latency is the time to the first event (from the start a replayed
  one; from now the run's next one, so mostly the run's pace);
- metrics: GetMetrics (the records since the last it saw, now and then the newest 10) and GetRun
  in turn;
- limits: every 2 s CreateEnvironments with count --max_environments + 1, and every 10 s a burst
  of 128 Evaluate calls (more than --rpc_threads 8 + --rpc_queue 64 can hold): their
  RESOURCE_EXHAUSTED answers are the deliberate ones, and the only ones allowed.

Bounded: every call has a deadline (--deadline_s), every client stops at D or after
--max_calls_per_client calls, and a client still running 2 deadlines after D is a failure.

The conditions (each failure is printed; exit status 1):
- no error but the limits client's RESOURCE_EXHAUSTED (any other code, RESOURCE_EXHAUSTED from any
  other call, a reply that fails a client's check, a client that hangs);
- the server's thread count, sampled every 50 ms, at most the executor's --rpc_threads + a fixed
  allowance: server_harness.OTHER_THREADS (16 here: main, the signal watcher, gRPC's own) + 1 per
  running run (its worker) + 2 per watch client (each WatchRun stream has a thread of its own,
  which notices a cancel within its 250 ms wait, so a client that reopens every >= 1 s holds at
  most the ending stream's and the new one's); nothing else in the server makes threads per call;
- the RSS at D no more than 10% above the RSS at D/2.

The last line is `requests_per_s=... errors=... peak_threads=... thread_bound=... rss_growth=...`.
"""
import argparse
import json
import os
import random
import shutil
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
import grpc  # noqa: E402

from cadp_client import _proto as pb  # noqa: E402
from cadp_client.tensors import from_numpy, to_numpy  # noqa: E402
from server_harness import (OTHER_THREADS, ServerProcess, proc_status, thread_names,  # noqa: E402
                            wait_until)

E, P, T = pb.environment_pb2, pb.policy_pb2, pb.training_pb2
SCENARIO = "combat/3m"
ROLES = ["step", "act_env", "act_session", "watch", "step", "act_env", "act_session", "metrics"]
# The background run: small and quick, one learner thread (no helper threads), a small replay
# buffer that is full before the clients start (its memory does not grow during the measurement).
# It logs every 2000 steps, a fifth of PyMARL's interval, so that the watchers get events every
# second or so. A run keeps its whole log in memory (each record twice, in its metrics and its
# event log), so logging faster grows the server by design: every 500 steps (12 records/s here),
# the run alone, without a client, grew the RSS 9.5% between 30 s and 60 s; every 5000, 3.5%.
RUN_OVERRIDES = {
    "t_max": "100000000", "agent.hidden_dim": "16", "agent.attention_embed_dim": "8",
    "agent.attention_heads": "2", "mixer.qmix.embed_dim": "8", "learner.batch_size": "8",
    "learner.buffer_size": "32", "learner.threads": "1", "log_interval_t_env": "2000",
    "evaluation.test_interval": "10000", "evaluation.test_episodes": "2",
    "checkpoint.interval_t_env": "10000", "checkpoint.keep": "2",
}
MAX_ENVIRONMENTS = 1024
RPC_THREADS, RPC_QUEUE = 8, 64
EVALUATE_BURST = 128
RSS_GROWTH_LIMIT = 0.10


def percentile(sorted_values, q):
    if not sorted_values:
        return float("nan")
    i = min(len(sorted_values) - 1, max(0, int(round(q * (len(sorted_values) - 1)))))
    return sorted_values[i]


class Stats:
    """Latencies by RPC and answers by code, from every client (thread-safe)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.latency = {}     # rpc: [seconds]
        self.codes = {}       # code name: count (OK included)
        self.deliberate = {}  # rpc: RESOURCE_EXHAUSTED answers the limits client asked for
        self.errors = []      # (rpc, code, details), the first 20 kept
        self.error_count = 0

    def ok(self, rpc, seconds):
        with self.lock:
            self.latency.setdefault(rpc, []).append(seconds)
            self.codes["OK"] = self.codes.get("OK", 0) + 1

    def failed(self, rpc, code, details, deliberate=False):
        with self.lock:
            self.codes[code] = self.codes.get(code, 0) + 1
            if deliberate and code == "RESOURCE_EXHAUSTED":
                self.deliberate[rpc] = self.deliberate.get(rpc, 0) + 1
                return
            self.error_count += 1
            if len(self.errors) < 20:
                self.errors.append((rpc, code, details))


class ClientCheck(Exception):
    """A reply that is OK but wrong (shapes, an illegal action)."""


class LoadClient:
    """One client: a channel of its own and a loop of its role's calls until `end`."""

    def __init__(self, index, role, address, run_id, stats, end, args):
        self.index, self.role, self.run_id, self.stats, self.end = index, role, run_id, stats, end
        self.deadline, self.max_calls = args.deadline_s, args.max_calls_per_client
        self.rng = random.Random(index)
        self.channel = grpc.insecure_channel(address)
        self.env = pb.environment_pb2_grpc.EnvironmentServiceStub(self.channel)
        self.policy = pb.policy_pb2_grpc.PolicyServiceStub(self.channel)
        self.training = pb.training_pb2_grpc.TrainingServiceStub(self.channel)
        self.calls = 0
        self.env_ids = []
        self.finished = False

    def call(self, stub, rpc, request, deliberate=False):
        """stub.rpc(request) under the deadline, timed; None when it failed (counted)."""
        self.calls += 1
        start = time.monotonic()
        try:
            reply = getattr(stub, rpc)(request, timeout=self.deadline)
        except grpc.RpcError as e:
            self.stats.failed(rpc, e.code().name, e.details(), deliberate)
            return None
        self.stats.ok(rpc, time.monotonic() - start)
        return reply

    def more(self):
        return time.monotonic() < self.end and self.calls < self.max_calls

    def run(self):
        try:
            getattr(self, "_" + self.role)()
        except ClientCheck as e:
            self.stats.failed(self.role, "CLIENT_CHECK", str(e))
        except Exception as e:  # a bug of this script or a reply it cannot read: an error too
            self.stats.failed(self.role, "CLIENT_EXCEPTION", repr(e))
        finally:
            if self.env_ids:
                self.call(self.env, "CloseEnvironments",
                          E.CloseEnvironmentsRequest(env_ids=self.env_ids))
            self.channel.close()
            self.finished = True

    # --- environments ---

    def _open_envs(self):
        r = self.call(self.env, "CreateEnvironments", E.CreateEnvironmentsRequest(
            scenario=SCENARIO, count=2, seed=1000 * self.index))
        if r is None:
            return None
        self.env_ids = list(r.env_ids)
        reset = self.call(self.env, "ResetEnvironments",
                          E.ResetEnvironmentsRequest(env_ids=self.env_ids))
        return reset.batch if reset is not None else None

    def _random_actions(self, batch):
        avail = to_numpy(batch.avail_actions)
        actions = []
        for b in range(avail.shape[0]):
            for n in range(avail.shape[1]):
                choices = np.flatnonzero(avail[b, n])
                if len(choices) == 0:
                    raise ClientCheck("no available action for env %d agent %d" % (b, n))
                actions.append(int(self.rng.choice(list(choices))))
        return actions

    def _reset_ended(self, batch):
        """Resets the environments whose episode ended; returns a batch for every env or None."""
        ended = [i for i, t in enumerate(batch.terminated) if t]
        if not ended:
            return batch
        r = self.call(self.env, "ResetEnvironments",
                      E.ResetEnvironmentsRequest(env_ids=self.env_ids))
        return r.batch if r is not None else None

    def _step(self):
        batch = self._open_envs()
        while batch is not None and self.more():
            r = self.call(self.env, "StepEnvironments", E.StepEnvironmentsRequest(
                env_ids=self.env_ids, actions=self._random_actions(batch)))
            batch = self._reset_ended(r.batch) if r is not None else None

    def _act_env(self):
        batch = self._open_envs()
        k = 0
        while batch is not None and self.more():
            k += 1
            mode = P.EXECUTION_MODE_CENTRALIZED if k % 2 else P.EXECUTION_MODE_DECENTRALIZED
            r = self.call(self.policy, "Act", P.ActRequest(
                run_id=self.run_id, mode=mode, env_ids=self.env_ids, step_environments=True,
                return_q_values=k % 5 == 0))
            if r is None:
                return
            if len(r.actions) != 2 * 3 or len(r.batch.terminated) != 2:
                raise ClientCheck("Act on environments: %d actions, %d envs stepped" % (
                    len(r.actions), len(r.batch.terminated)))
            batch = self._reset_ended(r.batch)

    def _act_session(self):
        batch = self._open_envs()
        session = "load-%d" % self.index
        reset = True
        while batch is not None and self.more():
            r = self.call(self.policy, "Act", P.ActRequest(
                run_id=self.run_id, session_id=session, reset=reset,
                observations=batch.observations, avail_actions=batch.avail_actions))
            if r is None:
                return
            reset = False
            avail = to_numpy(batch.avail_actions)
            avail = avail.reshape(-1, avail.shape[-1])
            if len(r.actions) != avail.shape[0]:
                raise ClientCheck("Act on a session: %d actions for %d agents" % (
                    len(r.actions), avail.shape[0]))
            for a, mask in zip(r.actions, avail):
                if not mask[a]:
                    raise ClientCheck("Act on a session chose unavailable action %d" % a)
            step = self.call(self.env, "StepEnvironments", E.StepEnvironmentsRequest(
                env_ids=self.env_ids, actions=list(r.actions)))
            if step is None:
                return
            if any(step.batch.terminated):
                reset = True
            batch = self._reset_ended(step.batch)
        self.call(self.policy, "CloseSession", P.CloseSessionRequest(
            run_id=self.run_id, session_id=session))

    # --- training ---

    def _watch(self):
        k = 0
        while self.more():
            k += 1
            self.calls += 1
            start = time.monotonic()
            from_start = k % 2 == 1
            # From the start the first event is history, answered at once; from now it is the
            # run's next event, so that latency is mostly the run's pace.
            name = "WatchRun/from_start" if from_start else "WatchRun/from_now"
            stream = self.training.WatchRun(
                T.WatchRunRequest(run_id=self.run_id, from_start=from_start),
                timeout=self.deadline)
            cancelled = threading.Event()

            def cancel(stream=stream, cancelled=cancelled):
                cancelled.set()
                stream.cancel()

            timer = threading.Timer(min(self.rng.uniform(1.0, 3.0),
                                        max(0.0, self.end - time.monotonic())), cancel)
            timer.start()
            first = True
            try:
                for event in stream:
                    if first:
                        self.stats.ok(name, time.monotonic() - start)
                        first = False
                    if event.run_id != self.run_id:
                        raise ClientCheck("WatchRun: an event of run %r" % event.run_id)
            except grpc.RpcError as e:
                if not (cancelled.is_set() and e.code() == grpc.StatusCode.CANCELLED):
                    self.stats.failed("WatchRun", e.code().name, e.details())
                    return
            finally:
                timer.cancel()
            if first and not cancelled.is_set():
                raise ClientCheck("WatchRun ended without an event")

    def _metrics(self):
        # A dashboard's polling: the records since the last one seen, the newest 10 now and
        # then, and the run's status.
        k, since = 0, 0
        while self.more():
            k += 1
            if k % 2:
                r = self.call(self.training, "GetMetrics", T.GetMetricsRequest(
                    run_id=self.run_id, since_t_env=since, limit=10 if k % 10 == 1 else 0))
                if r is not None and r.points:
                    if any(p.t_env < since for p in r.points):
                        raise ClientCheck("GetMetrics since t_env %d answered older records" %
                                          since)
                    since = r.points[-1].t_env + 1
            else:
                r = self.call(self.training, "GetRun", T.GetRunRequest(run_id=self.run_id))
                if r is not None and r.run.state != T.RUN_STATE_RUNNING:
                    raise ClientCheck("GetRun: the background run is %s" %
                                      T.RunState.Name(r.run.state))
            if r is None:
                return

    def _idle(self):
        time.sleep(max(0.0, self.end - time.monotonic()))

    def _limits(self):
        k = 0
        while self.more():
            k += 1
            r = self.call(self.env, "CreateEnvironments", E.CreateEnvironmentsRequest(
                scenario=SCENARIO, count=MAX_ENVIRONMENTS + 1), deliberate=True)
            if r is not None:
                raise ClientCheck("CreateEnvironments of %d environments was not refused" %
                                  (MAX_ENVIRONMENTS + 1))
            if k % 5 == 1:
                self._evaluate_burst()
            time.sleep(max(0.0, min(2.0, self.end - time.monotonic())))

    def _evaluate_burst(self):
        request = T.EvaluateRequest(run_id=self.run_id, episodes=1,
                                    modes=[P.EXECUTION_MODE_DECENTRALIZED])
        futures = []
        for _ in range(EVALUATE_BURST):
            self.calls += 1
            futures.append((time.monotonic(), self.training.Evaluate.future(
                request, timeout=self.deadline)))
        for start, f in futures:
            try:
                f.result()
                self.stats.ok("Evaluate", time.monotonic() - start)
            except grpc.RpcError as e:
                self.stats.failed("Evaluate", e.code().name, e.details(), deliberate=True)


class Sampler:
    """The server's /proc/<pid>/status every `interval` s: (seconds since `t0`, threads, VmRSS,
    RssAnon, RssFile; kB), the peak VmHWM, and the thread names at the thread-count peak."""

    def __init__(self, pid, t0, interval=0.05):
        self.pid, self.t0, self.interval = pid, t0, interval
        self.samples, self.hwm_kb, self.peak, self.peak_names = [], 0, 0, {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def sample(self):
        try:
            s = proc_status(self.pid)
        except OSError:
            return None
        if s["Threads"] > self.peak:
            self.peak = s["Threads"]
            try:
                self.peak_names = thread_names(self.pid)
            except OSError:
                pass
        point = (time.monotonic() - self.t0, s["Threads"], s["VmRSS"], s.get("RssAnon", 0),
                 s.get("RssFile", 0))
        self.samples.append(point)
        self.hwm_kb = max(self.hwm_kb, s.get("VmHWM", 0))
        return point

    def _loop(self):
        while not self._stop.wait(self.interval):
            self.sample()

    def stop(self):
        self._stop.set()
        self._thread.join()

    def at(self, t):
        """(seconds, VmRSS, RssAnon, RssFile) of the last sample at or before t seconds."""
        before = [s for s in self.samples if s[0] <= t + 1e-3]
        return (round(before[-1][0], 2),) + before[-1][2:] if before else None

    def rss_at(self, t):
        """RSS (kB) of the last sample at or before t seconds."""
        sample = self.at(t)
        return sample[1] if sample else None


def prepare_run(address, deadline):
    """Creates and starts the background run; returns its id once it has acting weights and a
    full replay buffer."""
    channel = grpc.insecure_channel(address)
    training = pb.training_pb2_grpc.TrainingServiceStub(channel)
    policy = pb.policy_pb2_grpc.PolicyServiceStub(channel)
    env = pb.environment_pb2_grpc.EnvironmentServiceStub(channel)
    try:
        run = training.CreateRun(T.CreateRunRequest(
            preset="qmix_cadp", overrides=dict(RUN_OVERRIDES, scenario=SCENARIO), start=True),
            timeout=60).run
        envs = env.CreateEnvironments(E.CreateEnvironmentsRequest(scenario=SCENARIO, count=1),
                                      timeout=deadline)
        env.ResetEnvironments(E.ResetEnvironmentsRequest(env_ids=envs.env_ids), timeout=deadline)

        def acts():
            try:
                policy.Act(P.ActRequest(run_id=run.run_id, env_ids=envs.env_ids),
                           timeout=deadline)
                return True
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.FAILED_PRECONDITION:  # no learner step yet
                    raise
                return False

        wait_until(acts, 120, "the background run's first learner step")
        buffer = int(RUN_OVERRIDES["learner.buffer_size"])
        wait_until(lambda: training.GetRun(T.GetRunRequest(run_id=run.run_id),
                                         timeout=deadline).run.episode >= buffer,
                 120, "the background run's replay buffer to fill")
        env.CloseEnvironments(E.CloseEnvironmentsRequest(env_ids=envs.env_ids), timeout=deadline)
        return run.run_id
    finally:
        channel.close()


def run_load(bin_dir, clients=64, duration=60.0, deadline_s=60.0, max_calls_per_client=100000,
             keep_data=False, log=print, roles=None):
    """Runs the load; returns the report (a dict; report["failures"] lists the conditions that
    failed, empty when all held)."""
    args = argparse.Namespace(deadline_s=deadline_s, max_calls_per_client=max_calls_per_client)
    data = tempfile.mkdtemp(prefix="cadp_load_")
    server = ServerProcess(os.path.join(bin_dir, "cadp-server"), os.path.join(data, "data"),
                           "--rpc_threads=%d" % RPC_THREADS, "--rpc_queue=%d" % RPC_QUEUE,
                           "--max_environments=%d" % MAX_ENVIRONMENTS)
    report = {"clients": clients, "duration_s": duration, "failures": []}
    try:
        run_id = prepare_run(server.address, deadline_s)
        pattern = roles or ROLES
        roles = [pattern[i % len(pattern)] for i in range(clients)]
        if clients >= 2 and pattern is ROLES:
            roles[0] = "limits"
        watchers = roles.count("watch")
        stats = Stats()
        t0 = time.monotonic()
        end = t0 + duration
        sampler = Sampler(server.pid, t0)
        workers = [LoadClient(i, role, server.address, run_id, stats, end, args)
                   for i, role in enumerate(roles)]
        threads = [threading.Thread(target=w.run, daemon=True) for w in workers]
        for t in threads:
            t.start()
        time.sleep(max(0.0, duration / 2 - (time.monotonic() - t0)))
        sampler.sample()
        time.sleep(max(0.0, end - time.monotonic()))
        sampler.sample()
        for t in threads:
            t.join(timeout=max(0.0, end + 2 * deadline_s - time.monotonic()))
        elapsed = time.monotonic() - t0
        sampler.stop()
        hung = [w.index for w in workers if not w.finished]
        if hung:
            report["failures"].append("clients %s still running %.0f s after the end" % (
                hung, elapsed - duration))

        # The figures.
        total = sum(len(v) for v in stats.latency.values())
        report["requests_per_s"] = total / duration
        report["rpcs"] = {
            rpc: {"calls": len(v), "p50_ms": 1e3 * percentile(sorted(v), 0.5),
                  "p99_ms": 1e3 * percentile(sorted(v), 0.99)}
            for rpc, v in sorted(stats.latency.items())}
        report["codes"] = dict(sorted(stats.codes.items()))
        report["deliberate_resource_exhausted"] = stats.deliberate
        report["errors"] = stats.error_count
        report["first_errors"] = stats.errors
        running_runs = 1
        fixed = OTHER_THREADS + running_runs + 2 * watchers
        report["threads"] = {
            "peak": max(s[1] for s in sampler.samples), "bound": RPC_THREADS + fixed,
            "executor": RPC_THREADS, "fixed": fixed, "other_threads": OTHER_THREADS,
            "runs": running_runs, "watch_clients": watchers,
            "start": sampler.samples[0][1], "peak_names": sampler.peak_names,
            "samples": len(sampler.samples)}
        rss_half, rss_end = sampler.rss_at(duration / 2), sampler.rss_at(duration)
        report["rss_kb"] = {"peak_hwm": sampler.hwm_kb, "start": sampler.samples[0][2],
                            "half": rss_half, "end": rss_end,
                            "growth": (rss_end - rss_half) / rss_half,
                            # (s, VmRSS, RssAnon, RssFile) every 5 s: where a growth came from
                            "every_5_s": [sampler.at(t) for t in range(5, int(duration) + 1, 5)]}
        report["server_alive"] = server.alive()

        if stats.error_count:
            report["failures"].append("%d errors besides deliberate RESOURCE_EXHAUSTED: %s" % (
                stats.error_count, stats.errors[:5]))
        if report["threads"]["peak"] > report["threads"]["bound"]:
            report["failures"].append("peak %d threads > bound %d (%s)" % (
                report["threads"]["peak"], report["threads"]["bound"], sampler.peak_names))
        if report["rss_kb"]["growth"] > RSS_GROWTH_LIMIT:
            report["failures"].append("RSS grew %.1f%% between %g s and %g s (%d -> %d kB)" % (
                100 * report["rss_kb"]["growth"], duration / 2, duration, rss_half, rss_end))
        if not server.alive():
            report["failures"].append("the server died: %s" % server.log()[-2000:])
        else:
            channel = grpc.insecure_channel(server.address)
            pb.training_pb2_grpc.TrainingServiceStub(channel).StopRun(
                T.StopRunRequest(run_id=run_id), timeout=deadline_s)
            channel.close()
    finally:
        code = server.terminate(timeout=30)
        if code != 0:
            report["failures"].append("the server exited %s after SIGTERM: %s" % (
                code, server.log()[-2000:]))
        if keep_data:
            log("data dir and server log kept in %s" % data)
        else:
            shutil.rmtree(data, ignore_errors=True)
    return report


def print_report(report, log=print):
    log("%d clients, %g s: %.1f requests/s" % (report["clients"], report["duration_s"],
                                                report["requests_per_s"]))
    log("%-20s %8s %10s %10s" % ("rpc", "calls", "p50 ms", "p99 ms"))
    for rpc, r in report["rpcs"].items():
        log("%-20s %8d %10.2f %10.2f" % (rpc, r["calls"], r["p50_ms"], r["p99_ms"]))
    log("answers by code: %s" % report["codes"])
    log("deliberate RESOURCE_EXHAUSTED: %s" % report["deliberate_resource_exhausted"])
    log("errors: %d %s" % (report["errors"], report["first_errors"][:5]))
    th = report["threads"]
    log("threads: %d at start, peak %d, bound %d = executor %d + %d (%d main/watcher/gRPC + %d "
        "run worker + 2 x %d WatchRun clients); at the peak: %s" % (
            th["start"], th["peak"], th["bound"], th["executor"], th["fixed"],
            th["other_threads"], th["runs"], th["watch_clients"],
            ", ".join("%s %d" % kv for kv in sorted(th["peak_names"].items()))))
    rss = report["rss_kb"]
    log("RSS: peak (VmHWM) %.1f MiB, at start %.1f MiB, at %g s %.1f MiB, at %g s %.1f MiB: "
        "growth %+.2f%%" % (rss["peak_hwm"] / 1024, rss["start"] / 1024,
                            report["duration_s"] / 2, rss["half"] / 1024, report["duration_s"],
                            rss["end"] / 1024, 100 * rss["growth"]))
    for f in report["failures"]:
        log("FAILED: %s" % f)
    log("requests_per_s=%.1f errors=%d peak_threads=%d thread_bound=%d rss_growth=%.4f %s" % (
        report["requests_per_s"], report["errors"], th["peak"], th["bound"], rss["growth"],
        "load=ok" if not report["failures"] else "load=FAILED"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin_dir", default=os.path.join(ROOT, "build", "bin"),
                        help="where cadp-server is (default: build/bin)")
    parser.add_argument("--clients", type=int, default=64)
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of load")
    parser.add_argument("--deadline_s", type=float, default=60.0, help="deadline of every call")
    parser.add_argument("--max_calls_per_client", type=int, default=100000)
    parser.add_argument("--json", help="also write the report as JSON to this file")
    parser.add_argument("--keep", action="store_true", help="keep the data dir and server log")
    parser.add_argument("--roles", help="comma-separated roles to cycle through instead of the "
                        "mix (step, act_env, act_session, watch, metrics, limits): to find "
                        "which calls a figure comes from")
    args = parser.parse_args()
    if args.clients < 1 or args.duration <= 0:
        parser.error("--clients and --duration must be positive")
    report = run_load(args.bin_dir, args.clients, args.duration, args.deadline_s,
                      args.max_calls_per_client, args.keep,
                      roles=args.roles.split(",") if args.roles else None)
    print_report(report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2, sort_keys=True)
            f.write("\n")
    return 1 if report["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
