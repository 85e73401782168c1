#!/usr/bin/env python3
"""bench_file_formats of a base commit's json.cc and npz.cc beside this tree's, in one command.

    /usr/bin/python3 bench/file_formats_ab.py --base main

Builds bench/bench_file_formats.cc (this tree's) twice with g++ -O3 -march=native: once against
the base commit's core/util/json*.{h,cc} and clients/cpp/npz.{h,cc} (git show, into a temporary
folder) and once against this tree's, then runs the two alternately, --rounds times each, and
prints for every figure the best of each side and the ratio this tree / base (below 1: faster
here). The figures are microseconds per call (docs/architecture.md, "Libraries we use and code we
keep"). Needs the `build` packages of scripts/packages.txt (absl, nlohmann-json3-dev, libzip-dev).
"""
import argparse
import os
import subprocess
import sys
import tempfile

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
# What Json and the npz functions are made of (json_parse.cc only since nlohmann/json parses).
SOURCES = ["core/util/json.h", "core/util/json.cc", "core/util/json_parse.cc", "clients/cpp/npz.h",
           "clients/cpp/npz.cc"]
PKG = ["libzip", "absl_status", "absl_statusor", "absl_strings", "absl_str_format"]


def build(include_dir, out):
    flags = subprocess.run(["pkg-config", "--cflags", "--libs"] + PKG, check=True,
                           capture_output=True, text=True).stdout.split()
    sources = [os.path.join(ROOT, "bench", "bench_file_formats.cc")]
    sources += [os.path.join(include_dir, s) for s in SOURCES
                if s.endswith(".cc") and os.path.exists(os.path.join(include_dir, s))]
    subprocess.run(["nice", "-n", "5", "g++", "-std=c++20", "-O3", "-DNDEBUG", "-march=native",
                    "-I" + include_dir, "-I" + ROOT] + sources + flags + ["-o", out], check=True)


def figures(binary, seconds):
    """{(name, key): value} from one run's named lines (json=... or npz=...)."""
    out = subprocess.run([binary, "--seconds", str(seconds)], check=True, capture_output=True,
                         text=True).stdout
    result = {}
    for line in out.splitlines():
        pairs = [p.split("=", 1) for p in line.split()]
        if pairs[0][0] not in ("json", "npz"):
            continue
        name = "%s=%s" % tuple(pairs[0])
        for key, value in pairs[1:]:
            if key.endswith("_us"):
                result[(name, key)] = float(value)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="main", help="the commit to compare with")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=0.2, help="per timing round")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base_dir = os.path.join(tmp, "base")
        for path in SOURCES:
            shown = subprocess.run(["git", "-C", ROOT, "show", "%s:%s" % (args.base, path)],
                                   capture_output=True)
            if shown.returncode != 0:
                continue  # not at the base
            os.makedirs(os.path.dirname(os.path.join(base_dir, path)), exist_ok=True)
            with open(os.path.join(base_dir, path), "wb") as f:
                f.write(shown.stdout)
        binaries = {side: os.path.join(tmp, "bench_" + side) for side in ("base", "tree")}
        build(base_dir, binaries["base"])
        build(ROOT, binaries["tree"])
        best = {"base": {}, "tree": {}}
        for _ in range(args.rounds):
            for side in ("base", "tree"):
                for key, value in figures(binaries[side], args.seconds).items():
                    best[side][key] = min(value, best[side].get(key, value))
    print("base=%s rounds=%d" % (args.base, args.rounds))
    for key in best["tree"]:
        b, t = best["base"][key], best["tree"][key]
        print("%s %s base=%.2f tree=%.2f ratio=%.2f" % (key[0], key[1], b, t, t / b))
    return 0


if __name__ == "__main__":
    sys.exit(main())
