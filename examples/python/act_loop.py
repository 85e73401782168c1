#!/usr/bin/env python3
"""Act with a trained run's policy on a server-owned environment, step by step, in centralized
(CADP(C)) and decentralized (CADP(D)) mode.

    /usr/bin/python3 examples/python/act_loop.py --address 127.0.0.1:50051 --run_id run-1

Without --run_id it first trains a tiny run so that there are weights to act with.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "clients", "python"))

from cadp_client import Client  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", default="127.0.0.1:50051")
    parser.add_argument("--run_id", default="")
    parser.add_argument("--scenario", default="combat/3m")
    args = parser.parse_args()
    with Client(args.address, timeout=60) as client:
        if args.run_id:
            run = client.run(args.run_id)
        else:
            run = client.create_run("qmix_cadp", args.scenario, start=True, overrides={
                "t_max": 3000, "learner.batch_size": 8, "evaluation.test_episodes": 2})
            run.wait(timeout=600)
            print("trained %s" % run.run_id)
        for mode, name in (("c", "centralized"), ("d", "decentralized")):
            with client.create_environments(args.scenario, seed=1) as envs:
                envs.reset()
                total, done, step = 0.0, False, 0
                while not done:
                    result = run.act(envs, mode=mode, step=True, q_values=True)
                    step += 1
                    total += float(result.batch.reward[0])
                    done = bool(result.batch.done[0])
                    print("%s step %2d actions %s reward %.3f" % (
                        name, step, result.actions[0].tolist(), result.batch.reward[0]))
                print("%s: return %.3f, battle_won %s" % (name, total,
                                                          result.batch.info[0]["battle_won"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
