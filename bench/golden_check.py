#!/usr/bin/env python3
"""The golden check of a refactor: two short seeded runs, trained by cadp-train built from a base
commit and by the binaries under test, must log bit-identical metrics.

    /usr/bin/python3 bench/golden_check.py --base e9b8d2e            # against build/bin
    /usr/bin/python3 bench/golden_check.py --base_bin DIR --bin_dir build/bin

The runs: qmix_cadp on combat/3m and qplex_cadp on matrix/nonmonotonic, seed 1, shortened, one
learner thread, the build's CADP_GEMM (both builds must use the same one). Every metrics.jsonl key
except the wall-clock ones (env_steps_per_s, learner_steps_per_s) must be equal, line for line.
Both sides run on this machine: -march=native and oneDNN's kernels round by CPU, so recorded
numbers from another machine would prove nothing. The base commit is built once (git archive,
Release, cadp-train only, under nice 19) into DATA/<commit>/ (DATA: --data_root, default
~/.cache/cadp-golden). Prints one line per run and ends with `golden=identical` or
`golden=DIFFERENT`; exits 1 on a difference.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
WALL_CLOCK_KEYS = {"env_steps_per_s", "learner_steps_per_s"}

# (preset, scenario, t_max, overrides): short, but long enough to pass T (pruning) and several
# target updates and evaluations.
RUNS = [
    ("qmix_cadp", "combat/3m", 20000,
     ["learner.threads=1", "log_interval_t_env=1000", "evaluation.test_interval=2500",
      "evaluation.test_episodes=8"]),
    ("qplex_cadp", "matrix/nonmonotonic", 3000,
     ["learner.threads=1", "log_interval_t_env=100", "evaluation.test_interval=200"]),
]


def build_base(commit, data_root):
    """cadp-train of `commit`, built once into DATA/<commit>/build; returns its bin folder."""
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", commit], check=True,
                            capture_output=True, text=True).stdout.strip()
    out = os.path.join(data_root, commit[:12])
    bin_dir = os.path.join(out, "build", "bin")
    if os.path.exists(os.path.join(bin_dir, "cadp-train")):
        return bin_dir
    src = os.path.join(out, "src")
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(src)
    archive = subprocess.Popen(["git", "-C", ROOT, "archive", commit], stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", src], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit("git archive %s failed" % commit)
    print("building cadp-train at %s into %s/build" % (commit[:12], out), flush=True)
    nice = ["nice", "-n", "19"]
    with open(os.path.join(out, "build.log"), "w") as log:
        subprocess.run(nice + ["cmake", "-S", src, "-B", os.path.join(out, "build"), "-G", "Ninja",
                               "-DCMAKE_BUILD_TYPE=Release", "-DCADP_BUILD_TESTS=OFF",
                               "-DCADP_BUILD_BENCHMARKS=OFF"], check=True, stdout=log,
                       stderr=subprocess.STDOUT)
        subprocess.run(nice + ["ninja", "-C", os.path.join(out, "build"), "cadp-train"],
                       check=True, stdout=log, stderr=subprocess.STDOUT)
    return bin_dir


def train(bin_dir, data_dir, preset, scenario, t_max, overrides):
    """Runs one seeded run to its end; returns its metrics records."""
    run_id = "%s-%s" % (preset, scenario.replace("/", "-"))
    cmd = [os.path.join(bin_dir, "cadp-train"), "--preset", preset, "--scenario", scenario,
           "--seed", "1", "--t_max", str(t_max), "--data_dir", data_dir, "--run_id", run_id]
    for o in overrides:
        cmd += ["--set", o]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(data_dir, "runs", run_id, "metrics.jsonl")) as f:
        return [json.loads(line) for line in f if line.strip()]


def first_difference(base, new):
    """None when the records agree in every key but the wall-clock ones, else a description."""
    if len(base) != len(new):
        return "%d records against %d" % (len(base), len(new))
    for i, (a, b) in enumerate(zip(base, new)):
        a = {k: v for k, v in a.items() if k not in WALL_CLOCK_KEYS}
        b = {k: v for k, v in b.items() if k not in WALL_CLOCK_KEYS}
        if a != b:
            keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            return "record %d (t_env %s) differs in %s" % (i, a.get("t_env"), ", ".join(keys))
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", help="the commit to compare with (built once)")
    parser.add_argument("--base_bin", help="or the base's bin folder, already built")
    parser.add_argument("--bin_dir", default=os.path.join(ROOT, "build", "bin"),
                        help="the binaries under test (default build/bin)")
    parser.add_argument("--data_root", default=os.path.expanduser("~/.cache/cadp-golden"))
    args = parser.parse_args()
    if not args.base and not args.base_bin:
        parser.error("give --base COMMIT or --base_bin DIR")
    base_bin = args.base_bin or build_base(args.base, args.data_root)
    identical = True
    with tempfile.TemporaryDirectory() as tmp:
        for preset, scenario, t_max, overrides in RUNS:
            base = train(base_bin, os.path.join(tmp, "base"), preset, scenario, t_max, overrides)
            new = train(args.bin_dir, os.path.join(tmp, "new"), preset, scenario, t_max,
                        overrides)
            diff = first_difference(base, new)
            identical = identical and diff is None
            print("run=%s/%s t_max=%d records=%d keys=%d %s" % (
                preset, scenario, t_max, len(new), len(new[-1]) if new else 0,
                "identical" if diff is None else "DIFFERENT: " + diff), flush=True)
    print("golden=%s base=%s bin_dir=%s" % ("identical" if identical else "DIFFERENT",
                                           args.base or base_bin, args.bin_dir))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
