"""Command line: python -m cadp_client COMMAND ... (run with /usr/bin/python3).

  scenarios [--prefix P]          list the registered scenarios with their sizes
  env-spec NAME [--json]          one scenario's spec (sizes, feature and action names, options)
  env-random NAME [--episodes K]  play random valid actions; print episodes, mean return, win rate
  render NAME --policy random|focus-fire --out battle.gif [--seed S]
                                  play one recorded episode and write it as an animated GIF
"""
import argparse
import json
import sys

import numpy as np

from cadp_client.client import CadpError, Client, DEFAULT_ADDRESS


def _scenarios(client: Client, args) -> int:
    for s in client.scenarios(args.prefix):
        sp = s.spec
        print("%-28s agents=%-3d actions=%-3d obs=%-4d state=%-4d limit=%-4d %s" % (
            s.name, sp.n_agents, sp.n_actions, sp.obs_size, sp.state_size, sp.episode_limit,
            s.description))
    return 0


def _env_spec(client: Client, args) -> int:
    s = client.scenario(args.name)
    if args.json:
        # The layout of cadpctl env-spec --json: the proto Scenario message with field names.
        out = {"name": s.name, "description": s.description, "spec": s.spec.to_dict(),
               "options": s.options}
        print(json.dumps(out, indent=2))
        return 0
    sp = s.spec
    print("%s: %s" % (s.name, s.description))
    for key, value in sp.env_info().items():
        print("  %-14s %d" % (key, value))
    print("  actions        %s" % ", ".join(sp.action_names))
    print("  obs features   %s" % ", ".join(sp.obs_feature_names))
    print("  state features %s" % ", ".join(sp.state_feature_names))
    for o in s.options:
        print("  option %s (default %s): %s" % (o["name"], o["default_value"], o["description"]))
    return 0


def _env_random(client: Client, args) -> int:
    rng = np.random.default_rng(args.seed)
    returns, wins = [], 0
    with client.create_environments(args.name, count=1, seed=args.seed) as envs:
        for _ in range(args.episodes):
            batch, total = envs.reset(), 0.0
            while True:
                avail = batch.avail_actions[0]
                actions = [int(rng.choice(np.flatnonzero(row))) for row in avail]
                batch = envs.step([actions])
                total += float(batch.reward[0])
                if batch.done[0]:
                    wins += int(batch.info[0]["battle_won"])
                    break
            returns.append(total)
    print("episodes=%d mean_return=%.4f win_rate=%.4f" % (
        len(returns), float(np.mean(returns)), wins / max(1, len(returns))))
    return 0


def _render(client: Client, args) -> int:
    from cadp_client import plot
    rng = np.random.default_rng(args.seed)
    with client.create_environments(args.name, seed=args.seed, record_frames=True) as envs:
        batch, total = envs.reset(), 0.0
        while not batch.done[0]:
            if args.policy == "focus-fire":
                actions = plot.focus_fire_actions(envs.frames()[-1], batch.avail_actions[0],
                                                  envs.spec.n_agents)
            else:
                actions = [int(rng.choice(np.flatnonzero(row))) for row in batch.avail_actions[0]]
            batch = envs.step([actions])
            total += float(batch.reward[0])
        frames = envs.frames()
    plot.render_episode(frames, args.out, fps=args.fps,
                        title="%s %s" % (args.name, args.policy))
    print("wrote %s: %d frames, return %.3f, battle_won %s" % (
        args.out, len(frames), total, batch.info[0]["battle_won"]))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cadp_client", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--address", default=DEFAULT_ADDRESS, help="server host:port")
    parser.add_argument("--timeout", type=float, default=30.0, help="deadline per call, seconds")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="list scenarios")
    p.add_argument("--prefix", default="")
    p.set_defaults(run=_scenarios)
    p = sub.add_parser("env-spec", help="one scenario's spec")
    p.add_argument("name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=_env_spec)
    p = sub.add_parser("env-random", help="random valid play")
    p.add_argument("name")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_env_random)
    p = sub.add_parser("render", help="play one recorded episode and write an animated GIF")
    p.add_argument("name")
    p.add_argument("--policy", choices=["random", "focus-fire"], default="focus-fire")
    p.add_argument("--out", default="battle.gif")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fps", type=int, default=4)
    p.set_defaults(run=_render)
    args = parser.parse_args(argv)
    try:
        with Client(args.address, timeout=args.timeout) as client:
            return args.run(client, args)
    except CadpError as e:
        print("error: %s" % e, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
