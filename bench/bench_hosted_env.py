#!/usr/bin/env python3
"""Client-hosted environments (issue 18): what hosting costs, in one command.

    /usr/bin/python3 bench/bench_hosted_env.py                 # build/bin, t_max 3000, 300 steps
    /usr/bin/python3 bench/bench_hosted_env.py --bin_dir /work/main/build/bin --t_max 10000

Starts its own cadp-server (BIN_DIR/cadp-server, port 0, a temporary data dir) and measures:

- training: the same seeded qmix_cadp run (small networks, runner.parallel_envs 1) on combat/3m
  and on remote/3m, a Python host (cadp_client.host) that forwards a server-owned combat/3m
  through EnvironmentService, as the equality test of tests/python/test_hosted.py does; each
  run's env_steps_per_s (the mean of its metrics records) and their ratio. A host of real SMAC
  pays the stream round trip but not the forwarding call, so the ratio is a lower bound.
- the per-step round trip: StepEnvironments from this process on remote/null, a host whose
  environment has 3m's sizes and does nothing (client -> server -> host -> server -> client),
  against StepEnvironments on matrix/penalty (a server-owned environment that does next to
  nothing); the difference of the medians is what one hosted step adds.

The last line is the summary: key=value pairs.
"""
import argparse
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cadp_client import Client, host  # noqa: E402
from server_harness import ServerProcess  # noqa: E402


class Forwarded:
    """SMAC's interface over a server-owned native environment (EnvironmentService): what a host
    of real StarCraft II does, with a native scenario standing in for it. Also the equality test's
    host (tests/python/test_hosted.py)."""

    def __init__(self, client, scenario):
        self.envs = client.create_environments(scenario)
        self.spec = self.envs.spec
        self.batch = None

    def get_env_info(self):
        s = self.spec
        return {"n_agents": s.n_agents, "n_actions": s.n_actions, "obs_shape": s.obs_size,
                "state_shape": s.state_size, "episode_limit": s.episode_limit,
                "unit_dim": s.unit_dim}

    def get_obs_feature_names(self):
        return self.spec.obs_feature_names

    def get_state_feature_names(self):
        return self.spec.state_feature_names

    def reset(self, seed=None):
        self.batch = self.envs.reset(None if seed is None else [seed])

    def step(self, actions):
        self.batch = self.envs.step([actions])
        return float(self.batch.reward[0]), bool(self.batch.terminated[0]), self.batch.info[0]

    def get_obs(self):
        return self.batch.obs[0]

    def get_state(self):
        return self.batch.state[0]

    def get_avail_actions(self):
        return self.batch.avail_actions[0]

    def close(self):
        self.envs.close()


class Null:
    """3m's sizes (3 agents, 9 actions, obs 30, state 48), constant outputs, never ends."""

    def __init__(self):
        self.obs = np.zeros((3, 30), np.float32)
        self.state = np.zeros(48, np.float32)
        self.avail = np.ones((3, 9), np.uint8)

    def get_env_info(self):
        return {"n_agents": 3, "n_actions": 9, "obs_shape": 30, "state_shape": 48,
                "episode_limit": 100000, "unit_dim": 0}

    def reset(self):
        pass

    def step(self, actions):
        return 0.0, False, {}

    def get_obs(self):
        return self.obs

    def get_state(self):
        return self.state

    def get_avail_actions(self):
        return self.avail

    def close(self):
        pass


SMALL = {"agent.hidden_dim": 32, "agent.attention_embed_dim": 16, "agent.attention_heads": 2,
         "mixer.qmix.embed_dim": 16, "learner.batch_size": 8, "learner.buffer_size": 200,
         "runner.parallel_envs": 1, "evaluation.test_episodes": 1, "log_interval_t_env": 500}


def train(client, scenario, t_max, base=None):
    if base is None:
        run = client.create_run("qmix_cadp", scenario, overrides=dict(SMALL, t_max=t_max, seed=3))
    else:
        run = client.create_run("qmix_cadp", scenario, config=dict(base, scenario=scenario))
    config = run.config()
    start = time.perf_counter()
    run.start()
    info = run.wait(timeout=3600)
    wall = time.perf_counter() - start
    if info["state"] != "COMPLETED":
        raise SystemExit("run on %s ended %s: %s" % (scenario, info["state"], info.get("error")))
    rates = [m["env_steps_per_s"] for m in run.metrics() if "env_steps_per_s" in m]
    return float(np.mean(rates)), info["t_env"], wall, config


def step_ms(client, scenario, steps):
    with client.create_environments(scenario) as envs:
        envs.reset()
        spec = envs.spec
        times = []
        for _ in range(steps):
            batch = None
            t0 = time.perf_counter()
            batch = envs.step([[0] * spec.n_agents])
            times.append((time.perf_counter() - t0) * 1e3)
            if batch.done[0]:
                envs.reset()
    return float(np.median(times)), float(np.percentile(times, 99))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bin_dir", default=os.path.join(ROOT, "build", "bin"))
    p.add_argument("--t_max", type=int, default=3000)
    p.add_argument("--steps", type=int, default=300, help="StepEnvironments calls per scenario")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as data:
        server = ServerProcess(os.path.join(args.bin_dir, "cadp-server"), os.path.join(data, "d"))
        try:
            with Client(server.address, timeout=60) as client:
                native, t_native, wall_native, config = train(client, "combat/3m", args.t_max)
                native_spec = client.scenario("combat/3m").spec
                with host(client, "remote/3m", lambda: Forwarded(client, "combat/3m"), slots=2,
                          seeded_resets=True, info_keys=native_spec.step_info_keys,
                          win_key=native_spec.win_key):
                    hosted, t_hosted, wall_hosted, _ = train(client, "remote/3m", args.t_max,
                                                             base=config)
                with host(client, "remote/null", Null, slots=1):
                    null_p50, null_p99 = step_ms(client, "remote/null", args.steps)
                matrix_p50, matrix_p99 = step_ms(client, "matrix/penalty", args.steps)
        finally:
            server.terminate()
    print("training qmix_cadp t_max %d: combat/3m %.0f env steps/s (%.1f s), remote/3m %.0f env "
          "steps/s (%.1f s)" % (args.t_max, native, wall_native, hosted, wall_hosted))
    print("StepEnvironments: matrix/penalty p50 %.3f ms p99 %.3f ms; remote/null p50 %.3f ms "
          "p99 %.3f ms" % (matrix_p50, matrix_p99, null_p50, null_p99))
    print("native_env_steps_per_s=%.0f hosted_env_steps_per_s=%.0f ratio=%.3f "
          "hosted_step_overhead_ms=%.3f native_step_p50_ms=%.3f hosted_step_p50_ms=%.3f" % (
              native, hosted, hosted / native, null_p50 - matrix_p50, matrix_p50, null_p50))


if __name__ == "__main__":
    main()
