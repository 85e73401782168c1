"""The server's threads stay bounded under a burst of blocking calls: 256 concurrent Evaluate calls
(each a few greedy test episodes, which hold an executor worker for tens of milliseconds) against
a server with --rpc_threads=2 --rpc_queue=4. Every call must be answered, OK or RESOURCE_EXHAUSTED
naming the flags, well within its deadline; some must be refused; and the server's thread count,
sampled from /proc/<pid>/status all through the burst, must stay within the executor's workers
plus a fixed allowance for everything else (gRPC's own threads, main, the signal watcher).

Before the executor each such call ran on a thread of its own (std::thread(...).detach()): the
same burst against that server (CADP_BIN_DIR=<old build>/bin) peaked at 207 to 267 threads in five
runs and answered every call OK (no RESOURCE_EXHAUSTED), so this test fails there."""
import threading
import time

import grpc

from cadp_client import Client
from cadp_client import _proto as pb
from server_harness import OTHER_THREADS, thread_count

RPC_THREADS, RPC_QUEUE = 2, 4
BURST = 256
# Threads of the server besides the executor's workers: server_harness.OTHER_THREADS (main, the
# signal watcher and gRPC's own; 16 on this 2-core machine, 3 more per core beyond), where one
# thread per call peaked at 207-267.
# Episodes per call: with a fresh (untrained) agent on combat/3m each Evaluate takes 25-90 ms here.
EPISODES = 200
DEADLINE_S = 60.0


class ThreadSampler:
    """Samples a process's thread count every millisecond on a thread of its own until stop()."""

    def __init__(self, pid):
        self.pid, self.samples, self._stop = pid, [], threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while not self._stop.is_set():
            self.samples.append(thread_count(self.pid))
            time.sleep(0.001)

    def stop(self):
        self._stop.set()
        self._thread.join()
        return self.samples


def small_executor_flags():
    # --undefok: a server built before the flags existed starts too, so that this test, run
    # against it (CADP_BIN_DIR), fails on its thread count rather than on its command line.
    return ("--rpc_threads=%d" % RPC_THREADS, "--rpc_queue=%d" % RPC_QUEUE,
            "--undefok=rpc_threads,rpc_queue")


def test_a_burst_of_blocking_calls_keeps_the_threads_bounded(fresh_server):
    s = fresh_server(*small_executor_flags())
    with Client(s.address, timeout=30) as c:
        run = c.create_run("iql", "combat/3m", overrides={"agent.hidden_dim": 16})
        assert c.health() == "SERVING"
        idle = thread_count(s.proc.pid)
        request = pb.training_pb2.EvaluateRequest(
            run_id=run.run_id, modes=[pb.policy_pb2.EXECUTION_MODE_DECENTRALIZED],
            episodes=EPISODES)
        # One call alone: a real answer, and long enough that a burst outruns two workers.
        c._training.Evaluate(request, timeout=DEADLINE_S)  # warm-up (first-call costs)
        started = time.monotonic()
        one = c._training.Evaluate(request, timeout=DEADLINE_S)
        alone_s = time.monotonic() - started
        assert one.results[0].episodes == EPISODES

        sampler = ThreadSampler(s.proc.pid)
        started = time.monotonic()
        futures = [c._training.Evaluate.future(request, timeout=DEADLINE_S) for _ in range(BURST)]
        answered, refused, other = 0, [], []
        for f in futures:
            try:
                assert f.result().results[0].episodes == EPISODES
                answered += 1
            except grpc.RpcError as e:
                (refused if e.code() == grpc.StatusCode.RESOURCE_EXHAUSTED else other).append(e)
        burst_s = time.monotonic() - started
        samples = sampler.stop()

        summary = ("idle %d threads, peak %d over %d samples; %d answered, %d refused in %.2f s "
                   "(one call alone %.3f s)" % (idle, max(samples), len(samples), answered,
                                                len(refused), burst_s, alone_s))
        print(summary)
        assert not other, "%s; other errors: %s" % (
            summary, sorted({"%s: %s" % (e.code(), e.details()) for e in other}))
        assert answered + len(refused) == BURST
        assert len(samples) >= 5, summary
        assert max(samples) <= RPC_THREADS + OTHER_THREADS, summary
        assert refused, "nothing was refused: %s" % summary
        assert answered >= RPC_THREADS, summary
        assert "--rpc_queue=%d" % RPC_QUEUE in refused[0].details(), refused[0].details()
        assert "--rpc_threads=%d" % RPC_THREADS in refused[0].details(), refused[0].details()
        assert burst_s < DEADLINE_S / 2, summary

        # The server is whole afterwards: healthy, and a blocking call goes through again.
        assert c.health() == "SERVING"
        assert c._training.Evaluate(request, timeout=DEADLINE_S).results[0].episodes == EPISODES
        assert thread_count(s.proc.pid) <= RPC_THREADS + OTHER_THREADS


def test_shutdown_answers_queued_calls_and_exits(fresh_server):
    """SIGTERM during a burst: every call ends (OK, RESOURCE_EXHAUSTED, or UNAVAILABLE/CANCELLED
    for the ones caught by the drain; never DEADLINE_EXCEEDED, a hang) and the server exits 0 in
    time. (It takes the whole grace period, here 1 s: with a client connection open, the server
    did so before the executor too.)"""
    s = fresh_server(*small_executor_flags(), "--shutdown_grace_s=1")
    with Client(s.address, timeout=30) as c:
        run = c.create_run("iql", "combat/3m", overrides={"agent.hidden_dim": 16})
        request = pb.training_pb2.EvaluateRequest(
            run_id=run.run_id, modes=[pb.policy_pb2.EXECUTION_MODE_DECENTRALIZED],
            episodes=EPISODES)
        futures = [c._training.Evaluate.future(request, timeout=DEADLINE_S) for _ in range(64)]
        time.sleep(0.05)
        started = time.monotonic()
        assert s.terminate(timeout=30) == 0
        exit_s = time.monotonic() - started
        codes = {}
        for f in futures:
            try:
                f.result()
                code = grpc.StatusCode.OK
            except grpc.RpcError as e:
                code = e.code()
            codes[code] = codes.get(code, 0) + 1
        allowed = {grpc.StatusCode.OK, grpc.StatusCode.RESOURCE_EXHAUSTED,
                   grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED}
        assert set(codes) <= allowed, codes
        print("exit %.2f s, %s" % (exit_s, codes))
        assert exit_s < 15, "the server took %.1f s to exit (%s)" % (exit_s, codes)
