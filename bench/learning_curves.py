#!/usr/bin/env python3
"""Runs presets x scenarios x seeds with build/bin/cadp-train and records the final test win
rates (CADP(C) and CADP(D), or the single test block of non-CADP presets) in docs/results.md.

    /usr/bin/python3 bench/learning_curves.py --presets qmix_cadp --scenarios combat/3m --seeds 1

"Final" is the mean of a run's last three evaluations. The table (mean and std over seeds, wall
time, the exact commands) replaces the block between the markers of docs/results.md; everything
else in that file is left alone. Runs go to --data_dir (default ./var/learning_curves).
"""
import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
BEGIN, END = "<!-- learning_curves:begin -->", "<!-- learning_curves:end -->"


def final_rates(metrics_path):
    records = [json.loads(line) for line in open(metrics_path) if line.strip()]
    out = {}
    for key, label in (("test_c_battle_won_mean", "C"), ("test_d_battle_won_mean", "D"),
                       ("test_battle_won_mean", "test")):
        values = [r[key] for r in records if key in r]
        if values:
            out[label] = sum(values[-3:]) / len(values[-3:])
    confidences = [r["self_confidence"] for r in records if "self_confidence" in r]
    if confidences:
        out["self_confidence"] = confidences[-1]
    out["t_env"] = records[-1]["t_env"] if records else 0
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="qmix_cadp")
    parser.add_argument("--scenarios", default="combat/3m")
    parser.add_argument("--seeds", default="1")
    parser.add_argument("--t_max", type=int, default=0, help="0: the preset's budget")
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    parser.add_argument("--data_dir", default=os.path.join(ROOT, "var", "learning_curves"))
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "results.md"))
    args = parser.parse_args()
    train = os.path.join(ROOT, "build", "bin", "cadp-train")
    rows = []
    for scenario in args.scenarios.split(","):
        for preset in args.presets.split(","):
            results, commands, seconds = [], [], []
            for seed in args.seeds.split(","):
                run_id = "%s-%s-s%s-%d" % (preset, scenario.replace("/", "-"), seed, time.time())
                cmd = [train, "--preset", preset, "--scenario", scenario, "--seed", seed,
                       "--data_dir", args.data_dir, "--run_id", run_id]
                if args.t_max:
                    cmd += ["--t_max", str(args.t_max)]
                for s in args.set:
                    cmd += ["--set", s]
                shown = " ".join(shlex.quote(os.path.relpath(c, ROOT) if c == train else c)
                                 for c in cmd if c not in (args.data_dir,)).replace(
                                     "--data_dir --run_id", "--data_dir DIR --run_id")
                commands.append(shown)
                print("$", shown, flush=True)
                start = time.time()
                subprocess.run(cmd, check=True)
                seconds.append(time.time() - start)
                results.append(final_rates(os.path.join(args.data_dir, "runs", run_id,
                                                        "metrics.jsonl")))
            rows.append((scenario, preset, results, commands, seconds))
    lines = [BEGIN, "", "| scenario | preset | seeds | t_env | CADP(C) / test | CADP(D) | "
             "self_confidence | minutes per run |", "|---|---|---|---|---|---|---|---|"]

    def stat(results, key):
        values = [r[key] for r in results if key in r]
        if not values:
            return "-"
        std = statistics.pstdev(values) if len(values) > 1 else 0.0
        return "%.3f +- %.3f" % (statistics.mean(values), std)

    for scenario, preset, results, commands, seconds in rows:
        c = stat(results, "C") if any("C" in r for r in results) else stat(results, "test")
        lines.append("| %s | %s | %d | %d | %s | %s | %s | %.1f |" % (
            scenario, preset, len(results), max(r["t_env"] for r in results), c,
            stat(results, "D"), stat(results, "self_confidence"),
            statistics.mean(seconds) / 60))
    lines += ["", "Commands (DIR = the data dir):", ""]
    for _, _, _, commands, _ in rows:
        lines += ["    " + c for c in commands]
    lines += ["", "Recorded %s by `/usr/bin/python3 bench/learning_curves.py %s`." % (
        time.strftime("%Y-%m-%d"), " ".join(shlex.quote(a) for a in sys.argv[1:])), "", END]
    text = open(args.out).read() if os.path.exists(args.out) else "# Results\n\n%s\n%s\n" % (BEGIN, END)
    if BEGIN not in text:
        text += "\n%s\n%s\n" % (BEGIN, END)
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    with open(args.out, "w") as f:
        f.write(head + "\n".join(lines) + tail)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
