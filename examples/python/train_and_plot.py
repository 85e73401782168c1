#!/usr/bin/env python3
"""Train CADP (QMIX backbone) on a server, watch it, and plot what it learned.

    /usr/bin/python3 examples/python/train_and_plot.py --address 127.0.0.1:50051 --out ./out

Writes OUT/learning_curves.png (test win rate of CADP(C) and CADP(D) against t_env, the pruning
start marked) and OUT/attention.png (the confidence matrices of the first step of an episode, in
centralized mode: after pruning they approach the identity). The default budget finishes in a few
minutes on a laptop-class CPU; raise --t_max for a policy that wins (docs/results.md).
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "clients", "python"))

from cadp_client import Client  # noqa: E402
from cadp_client import plot  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", default="127.0.0.1:50051")
    parser.add_argument("--scenario", default="combat/3m")
    parser.add_argument("--preset", default="qmix_cadp")
    parser.add_argument("--t_max", type=int, default=40000,
                        help="training env steps (default: a few minutes)")
    parser.add_argument("--out", default="./out")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)

    with Client(args.address, timeout=60) as client:
        overrides = {
            "t_max": args.t_max,
            # Pruning for the last third of the budget, evaluations ten times per run.
            "pruning.start_t_env": args.t_max * 2 // 3,
            "evaluation.test_interval": max(1000, args.t_max // 10),
            "evaluation.test_episodes": 16,
            "log_interval_t_env": max(500, args.t_max // 20),
            "exploration.epsilon_anneal_t_env": max(1000, args.t_max // 4),
        }
        run = client.create_run(preset=args.preset, scenario=args.scenario, overrides=overrides,
                                start=True)
        print("run %s: %s on %s, t_max %d" % (run.run_id, args.preset, args.scenario, args.t_max))
        for event in run.watch():
            if event["kind"] == "evaluation":
                print("t_env=%-7d %s battle_won_mean=%.3f return_mean=%.2f" % (
                    event["t_env"], "CADP(C)" if event["mode"] == "centralized" else "CADP(D)",
                    event["battle_won_mean"], event["return_mean"]))
            elif event["kind"] == "phase_change":
                print("t_env=%-7d phase -> %s" % (event["t_env"], event["phase"]))
            elif event["kind"] in ("finished", "failed"):
                print("run %s %s" % (run.run_id, event.get("state", event.get("error"))))
        curves = plot.learning_curves({run.run_id: run.metrics()},
                                      os.path.join(args.out, "learning_curves.png"),
                                      title="%s on %s" % (args.preset, args.scenario))
        with client.create_environments(args.scenario, seed=7) as envs:
            envs.reset()
            confidence = run.attention(envs, mode="c")[0]
        heatmap = plot.attention_heatmap(confidence, os.path.join(args.out, "attention.png"),
                                         title="CADP(C) confidence, first step")
        print("wrote %s and %s" % (curves, heatmap))
    return 0


if __name__ == "__main__":
    sys.exit(main())
