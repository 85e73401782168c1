"""Command line: python -m cadp_client COMMAND ... (run with /usr/bin/python3).

  scenarios [--prefix P]          list the registered scenarios with their sizes
  env-spec NAME [--json]          one scenario's spec (sizes, feature and action names, options)
  env-random NAME [--episodes K]  play random valid actions; print episodes, mean return, win rate
  env-script NAME POLICY [--episodes K] [--seed S] [--json]
                                  a scripted policy computed here from recorded frames; prints
                                  episodes, mean return, win rate, mean length (cadpctl
                                  env-script's episodes for the same seed)
  render NAME --policy POLICY --out battle.gif [--seed S]
                                  play one recorded episode and write it as an animated GIF
      POLICY: random, focus-fire, smac-heuristic or smac-heuristic-rest (combat/); random,
      run-and-shoot, pass-then-shoot or pass-and-square (football/)
  train --preset P --scenario S [--set PATH=VALUE ...] [--t_max N] [--watch]
                                  create and start a run; prints its id
  watch RUN_ID                    a live progress line until the run finishes
  runs                            list the runs
  eval RUN_ID [--mode both|c|d] [--episodes K] [--json]
  act RUN_ID --scenario S [--mode c|d] [--seed S] [--out episode.gif]
                                  play one episode with the run's policy, step by step (and
                                  render its frames as a GIF)
  attention RUN_ID --scenario S [--mode c|d] [--out attention.png]
                                  confidence matrices [H, N, N] at an episode's first step
  plot RUN_ID [RUN_ID ...] --out curves.png
                                  learning curves (test win rate of C and D against t_env)
  export RUN_ID --out policy.npz  the decentralized policy, for use without the server
  host MODULE:FACTORY --name remote/X [--slots K] [--seeded_resets] [--command_timeout S]
                                  serve environments made by MODULE.FACTORY() (SMAC's
                                  StarCraft2Env interface) as scenario remote/X until Ctrl-C
                                  (docs/hosted.md; needs an admin token where tokens are set)
"""
import argparse
import json
import sys

import numpy as np

from cadp_client import football, plot  # plot.py imports matplotlib only when it draws
from cadp_client.client import Client
from cadp_client.types import CadpError, DEFAULT_ADDRESS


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


COMBAT_POLICIES = ("random", "focus-fire", "smac-heuristic", "smac-heuristic-rest")


def _policy_family(name: str, policy: str) -> str:
    """"football" or "combat": the family of scenario `name`, whose scripts `policy` must be one
    of (SystemExit otherwise, before anything is created on the server)."""
    family, policies, other = (("football", football.POLICIES, "combat")
                               if name.startswith("football/")
                               else ("combat", COMBAT_POLICIES, "football"))
    if policy not in policies:
        raise SystemExit("error: %s is a %s policy; %s (%s) takes %s" % (
            policy, other, name, family, ", ".join(policies)))
    return family


def _scripted_actions(name: str, policy: str, envs, rng):
    """The client-side script `policy` for scenario `name`, as a function (batch, episode step) ->
    one action per agent; a fresh one per episode (smac-heuristic and the passing scripts keep a
    plan). The scripts read the latest recorded frame, so `envs` needs record_frames unless the
    policy is random."""
    family = _policy_family(name, policy)
    n_agents = envs.spec.n_agents
    if policy == "random":
        return lambda batch, step: [int(rng.choice(np.flatnonzero(row)))
                                    for row in batch.avail_actions[0]]
    if family == "football":
        script = football.scripted_policy(policy)
        return lambda batch, step: script(envs.frames()[-1], step)
    if policy == "focus-fire":
        return lambda batch, step: plot.focus_fire_actions(envs.frames()[-1],
                                                           batch.avail_actions[0], n_agents)
    targets = [-1] * n_agents  # smac-heuristic's per-episode memory
    return lambda batch, step: plot.smac_heuristic_actions(
        envs.frames()[-1], batch.avail_actions[0], n_agents, targets,
        rest=policy == "smac-heuristic-rest")


def _play_episode(envs, choose, seed=None):
    """One episode with choose(batch, step) -> actions; (return, length, won). With `seed` the
    reset restarts the environment's random stream."""
    batch, total, step = envs.reset(seeds=None if seed is None else [seed]), 0.0, 0
    while not batch.done[0]:
        batch = envs.step([choose(batch, step)])
        total += float(batch.reward[0])
        step += 1
    return total, step, batch.won(envs.spec)


def _env_random(client: Client, args) -> int:
    rng = np.random.default_rng(args.seed)
    returns, wins = [], 0
    with client.create_environments(args.name, count=1, seed=args.seed) as envs:
        choose = _scripted_actions(args.name, "random", envs, rng)
        for _ in range(args.episodes):
            total, _, won = _play_episode(envs, choose)
            returns.append(total)
            wins += int(won)
    print("episodes=%d mean_return=%.4f win_rate=%.4f" % (
        len(returns), float(np.mean(returns)), wins / max(1, len(returns))))
    return 0


def _env_script(client: Client, args) -> int:
    # The episodes of cadpctl env-script NAME POLICY --seed S (environments seeded S, the first
    # reset seeded S): a script that is an exact port plays the same episodes. random draws from
    # numpy's generator, so only its statistics agree.
    _policy_family(args.name, args.policy)
    if args.episodes < 1:
        raise SystemExit("error: --episodes must be >= 1, got %d" % args.episodes)
    rng = np.random.default_rng(args.seed)
    returns, lengths, wins = [], [], 0
    with client.create_environments(args.name, count=1, seed=args.seed,
                                    record_frames=args.policy != "random") as envs:
        for e in range(args.episodes):
            choose = _scripted_actions(args.name, args.policy, envs, rng)
            total, length, won = _play_episode(envs, choose, args.seed if e == 0 else None)
            returns.append(total)
            lengths.append(length)
            wins += int(won)
    episodes = len(returns)
    mean_return, win_rate = float(np.mean(returns)), wins / max(1, episodes)
    mean_length = float(np.mean(lengths))
    if args.json:  # cadpctl env-script --json's layout
        print(json.dumps({"scenario": args.name, "policy": args.policy, "episodes": episodes,
                          "win_rate": win_rate, "mean_return": mean_return,
                          "mean_length": mean_length}))
    else:
        print("episodes=%d mean_return=%.4f win_rate=%.4f mean_length=%.2f" % (
            episodes, mean_return, win_rate, mean_length))
    return 0


def _render(client: Client, args) -> int:
    if args.policy is None:
        args.policy = "pass-and-square" if args.name.startswith("football/") else "focus-fire"
    _policy_family(args.name, args.policy)
    rng = np.random.default_rng(args.seed)
    with client.create_environments(args.name, seed=args.seed, record_frames=True) as envs:
        choose = _scripted_actions(args.name, args.policy, envs, rng)
        total, _, won = _play_episode(envs, choose)
        frames = envs.frames()
    plot.render_episode(frames, args.out, fps=args.fps,
                        title="%s %s" % (args.name, args.policy))
    print("wrote %s: %d frames, return %.3f, %s %s" % (
        args.out, len(frames), total, envs.spec.win_key or "won", won))
    return 0


def _overrides(pairs):
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise SystemExit("--set takes PATH=VALUE, got %r" % pair)
        key, value = pair.split("=", 1)
        out[key] = value
    return out


def _progress_line(m: dict) -> str:
    test = ""
    if "test_c_battle_won_mean" in m:
        test = " test_won C=%.3f D=%.3f" % (m["test_c_battle_won_mean"], m["test_d_battle_won_mean"])
    elif "test_battle_won_mean" in m:
        test = " test_won=%.3f" % m["test_battle_won_mean"]
    return "t_env=%d episode=%d phase=%s eps=%.3f return=%.3f%s td=%s self_conf=%s" % (
        m["t_env"], m["episode"], m["phase"], m.get("epsilon", 0), m.get("train_return_mean", 0),
        test, "%.4g" % m["td_loss"] if "td_loss" in m else "-",
        "%.3f" % m["self_confidence"] if "self_confidence" in m else "-")


def _watch(client: Client, args) -> int:
    run = client.run(args.run_id)
    tty = sys.stdout.isatty()
    for event in run.watch(from_start=not args.from_now):
        if event["kind"] == "progress":
            line = _progress_line(event["metrics"])
            print(("\r" + line.ljust(120)) if tty else line, end="" if tty else "\n", flush=True)
        elif event["kind"] == "phase_change":
            print("%sphase -> %s%s" % ("\n" if tty else "", event["phase"],
                                      " (manual)" if event["manual"] else ""), flush=True)
        elif event["kind"] in ("finished", "failed"):
            print("%srun %s %s %s" % ("\n" if tty else "", args.run_id,
                                      event.get("state", "FAILED"), event.get("error", "")))
    return 0 if run.state != "FAILED" else 1


def _train(client: Client, args) -> int:
    overrides = _overrides(args.set)
    if args.t_max:
        overrides["t_max"] = args.t_max
    run = client.create_run(preset=args.preset, scenario=args.scenario, overrides=overrides,
                            start=True)
    print(run.run_id, flush=True)
    if args.watch:
        args.run_id, args.from_now = run.run_id, False
        return _watch(client, args)
    return 0


def _runs(client: Client, args) -> int:
    for r in client.runs():
        print("%-10s %-10s %-12s %-22s t_env=%-9d phase=%s" % (
            r["run_id"], r["state"], r["preset"], r["scenario"], r["t_env"], r["phase"]))
    return 0


def _eval(client: Client, args) -> int:
    results = client.run(args.run_id).evaluate(mode=args.mode, episodes=args.episodes)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for mode, r in results.items():
            print("%s: episodes=%d battle_won_mean=%.3f return_mean=%.3f episode_length_mean=%.1f" % (
                "CADP(C)" if mode == "c" else "CADP(D)", r["episodes"], r["battle_won_mean"],
                r["return_mean"], r["episode_length_mean"]))
    return 0


def _act(client: Client, args) -> int:
    run = client.run(args.run_id)
    with client.create_environments(args.scenario, seed=args.seed,
                                    record_frames=bool(args.out)) as envs:
        envs.reset()
        total, step, done = 0.0, 0, False
        while not done:
            r = run.act(envs, mode=args.mode, step=True)
            total += float(r.batch.reward[0])
            step += 1
            print("step %d actions %s reward %.3f" % (step, r.actions[0].tolist(), r.batch.reward[0]))
            done = bool(r.batch.done[0])
        print("return %.3f battle_won %s" % (total, r.batch.won(envs.spec)))
        if args.out:
            # What the trained policy does, frame by frame (docs/environments.md, "Exploits
            # closed": watch it before believing a win rate).
            frames = envs.frames()
            plot.render_episode(frames, args.out, fps=4,
                                title="%s %s (%s)" % (args.scenario, args.run_id, args.mode))
            print("wrote %s: %d frames" % (args.out, len(frames)))
    return 0


def _attention(client: Client, args) -> int:
    run = client.run(args.run_id)
    with client.create_environments(args.scenario, seed=args.seed) as envs:
        envs.reset()
        att = run.attention(envs, mode=args.mode)[0]
    np.set_printoptions(precision=3, suppress=True)
    for h, m in enumerate(att):
        print("head %d\n%s" % (h, m))
    if args.out:
        plot.attention_heatmap(att, args.out, title="%s %s confidence (%s)" % (
            args.run_id, args.scenario, "CADP(C)" if args.mode == "c" else "CADP(D)"))
        print("wrote %s" % args.out)
    return 0


def _plot(client: Client, args) -> int:
    plot.learning_curves({rid: client.run(rid).metrics() for rid in args.run_ids}, args.out)
    print("wrote %s" % args.out)
    return 0


def _export(client: Client, args) -> int:
    client.run(args.run_id).export(args.out)
    print("wrote %s" % args.out)
    return 0


def _factory(spec: str):
    """MODULE:FACTORY -> the callable (a class or a function of no arguments)."""
    import importlib
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise SystemExit("host: expected MODULE:FACTORY (e.g. mypkg.envs:make_env), got %r" % spec)
    target = importlib.import_module(module)
    for part in name.split("."):
        target = getattr(target, part)
    if not callable(target):
        raise SystemExit("host: %s is not callable" % spec)
    return target


def _host(client: Client, args) -> int:
    from cadp_client.hosting import host  # only this command needs it
    factory = _factory(args.factory)
    h = host(client, args.name, factory, slots=args.slots, seeded_resets=args.seeded_resets,
             command_timeout=args.command_timeout)
    print("hosting %s (%d slots; agents=%d actions=%d obs=%d state=%d limit=%d); Ctrl-C ends it"
          % (args.name, args.slots, h.spec.n_agents, h.spec.n_actions, h.spec.obs_size,
             h.spec.state_size, h.spec.episode_limit), flush=True)
    try:
        h.wait()
    except KeyboardInterrupt:
        pass
    finally:
        h.close()
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cadp_client", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--address", default=DEFAULT_ADDRESS, help="server host:port")
    parser.add_argument("--timeout", type=float, default=30.0, help="deadline per call, seconds")
    parser.add_argument("--tls_ca", help="PEM CA of the server's certificate: connect over TLS")
    parser.add_argument("--tls_cert", help="PEM client certificate, for mutual TLS")
    parser.add_argument("--tls_key", help="PEM key of --tls_cert")
    parser.add_argument("--token", help="sent as 'authorization: Bearer TOKEN' "
                        "(default: $CADP_TOKEN)")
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
    policies = list(COMBAT_POLICIES) + [p for p in football.POLICIES if p not in COMBAT_POLICIES]
    p = sub.add_parser("env-script", help="a client-side scripted policy: episodes, mean return, "
                       "win rate, mean length")
    p.add_argument("name")
    p.add_argument("policy", choices=policies, help="combat: %s; football: %s" % (
        ", ".join(COMBAT_POLICIES), ", ".join(football.POLICIES)))
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="cadpctl env-script --json's layout")
    p.set_defaults(run=_env_script)
    p = sub.add_parser("render", help="play one recorded episode and write an animated GIF")
    p.add_argument("name")
    p.add_argument("--policy", default=None, choices=policies,
                   help="default focus-fire (combat), pass-and-square (football)")
    p.add_argument("--out", default="battle.gif")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fps", type=int, default=4)
    p.set_defaults(run=_render)
    p = sub.add_parser("train", help="create and start a run")
    p.add_argument("--preset", default="qmix_cadp")
    p.add_argument("--scenario", default="combat/3m")
    p.add_argument("--set", action="append", metavar="PATH=VALUE")
    p.add_argument("--t_max", type=int, default=0)
    p.add_argument("--watch", action="store_true")
    p.set_defaults(run=_train)
    p = sub.add_parser("watch", help="follow a run")
    p.add_argument("run_id")
    p.add_argument("--from_now", action="store_true", help="skip the run's past events")
    p.set_defaults(run=_watch)
    p = sub.add_parser("runs", help="list runs")
    p.set_defaults(run=_runs)
    p = sub.add_parser("eval", help="greedy test episodes")
    p.add_argument("run_id")
    p.add_argument("--mode", choices=["both", "c", "d"], default="both")
    p.add_argument("--episodes", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=_eval)
    for name, fn, default_mode in (("act", _act, "d"), ("attention", _attention, "c")):
        p = sub.add_parser(name)
        p.add_argument("run_id")
        p.add_argument("--scenario", required=True)
        p.add_argument("--mode", choices=["c", "d"], default=default_mode)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", default="",
                       help="attention: a PNG of the matrices; act: an animated GIF of the episode")
        p.set_defaults(run=fn)
    p = sub.add_parser("plot", help="learning curves of runs")
    p.add_argument("run_ids", nargs="+")
    p.add_argument("--out", default="learning_curves.png")
    p.set_defaults(run=_plot)
    p = sub.add_parser("export", help="export the decentralized policy (.npz)")
    p.add_argument("run_id")
    p.add_argument("--out", default="policy.npz")
    p.set_defaults(run=_export)
    p = sub.add_parser("host", help="serve your own environments as a scenario remote/NAME")
    p.add_argument("factory", help="MODULE:FACTORY, called once per slot")
    p.add_argument("--name", required=True, help="the scenario, remote/NAME")
    p.add_argument("--slots", type=int, default=1)
    p.add_argument("--seeded_resets", action="store_true",
                   help="call reset(seed=...) when the server sends a seed (SMAC: leave off)")
    p.add_argument("--command_timeout", type=float, default=30.0,
                   help="seconds the server waits for each reply")
    p.set_defaults(run=_host)
    args = parser.parse_args(argv)
    try:
        with Client(args.address, timeout=args.timeout, ca_file=args.tls_ca,
                    cert_file=args.tls_cert, key_file=args.tls_key, token=args.token) as client:
            return args.run(client, args)
    except (CadpError, ValueError) as e:  # ValueError: a script that refuses the scenario
        print("error: %s" % e, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
