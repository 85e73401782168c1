"""The container files, checked by reading (no Docker engine runs here): every file the
Dockerfile copies exists, its packages come from scripts/packages.txt, and the runtime group
provides every shared library the binaries load."""
import os
import re
import shlex
import subprocess

import pytest

from conftest import ROOT

DOCKERFILE = os.path.join(ROOT, "docker", "Dockerfile")


def package_groups():
    groups = {}
    with open(os.path.join(ROOT, "scripts", "packages.txt")) as f:
        for line in f:
            m = re.match(r"^(\w+):\s*(.*)$", line.strip())
            if m:
                groups.setdefault(m.group(1), []).extend(m.group(2).split())
    return groups


def dockerfile_instructions():
    text = open(DOCKERFILE).read().replace("\\\n", " ")
    return [line.strip() for line in text.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def test_every_copied_file_exists():
    copies = [i for i in dockerfile_instructions() if i.startswith("COPY ")]
    assert copies
    for instruction in copies:
        parts = shlex.split(instruction)[1:]
        if parts[0].startswith("--from="):
            continue  # copies between stages
        for source in parts[:-1]:
            assert os.path.exists(os.path.join(ROOT, source)), source


def test_packages_come_from_the_list_through_setup():
    groups = package_groups()
    assert {"build", "runtime", "test"} <= set(groups)
    runs = [i for i in dockerfile_instructions() if i.startswith("RUN ")]
    used = re.findall(r"setup --packages (\w+)", " ".join(runs))
    assert used == ["build", "runtime"]
    assert "apt-get install" not in " ".join(runs), "install packages through scripts/setup"
    assert "tini" in groups["runtime"]


def test_runtime_essentials():
    instructions = dockerfile_instructions()
    text = "\n".join(instructions)
    assert instructions[0].startswith("FROM debian:bookworm-slim AS build")
    assert "FROM debian:bookworm-slim AS runtime" in text
    assert "-DCADP_NATIVE_ARCH=OFF" in text
    assert re.search(r"^USER (?!root)\w+", text, re.M)
    assert 'ENTRYPOINT ["/usr/bin/tini", "--", "cadp-server"]' in text
    assert "--address=0.0.0.0:50051" in text
    assert re.search(r"HEALTHCHECK .*cadpctl.*health", text)
    compose = open(os.path.join(ROOT, "docker", "compose.yaml")).read()
    assert '"127.0.0.1:50051:50051"' in compose
    assert re.search(r"volumes:\n\s+- cadp-data:/var/lib/cadp", compose)


@pytest.mark.parametrize("binary", ["cadp-server", "cadpctl"])
def test_runtime_group_provides_the_shared_libraries(binary):
    """Each library the binary loads belongs to a runtime package or to the base image."""
    path = os.path.join(ROOT, "build", "bin", binary)
    ldd = subprocess.run(["ldd", path], capture_output=True, text=True, check=True).stdout
    libs = re.findall(r"=> (/\S+)", ldd)
    runtime = set(package_groups()["runtime"])
    # In debian:bookworm-slim already: the C/C++ runtime, zlib, OpenSSL.
    base = {"libc6", "libgcc-s1", "libstdc++6", "zlib1g", "libssl3"}
    for lib in libs:
        owner = subprocess.run(["dpkg", "-S", os.path.realpath(lib)], capture_output=True,
                               text=True)
        if owner.returncode != 0:
            owner = subprocess.run(["dpkg", "-S", lib], capture_output=True, text=True)
        assert owner.returncode == 0, lib
        package = owner.stdout.split(":")[0]
        if package in base:
            continue
        # A library of a runtime package, or of a package those depend on (e.g. libre2-9 of
        # libgrpc29): check the dependency closure of the runtime group.
        assert package in runtime_closure(tuple(sorted(runtime))), (lib, package)


_closure_cache = {}


def runtime_closure(packages):
    if packages not in _closure_cache:
        out = subprocess.run(["apt-cache", "depends", "--recurse", "--no-recommends",
                              "--no-suggests", "--no-conflicts", "--no-breaks", "--no-replaces",
                              "--no-enhances", *packages], capture_output=True, text=True).stdout
        names = set(packages)
        for line in out.splitlines():
            line = line.strip()
            if line.startswith("Depends:") or line.startswith("PreDepends:"):
                names.add(line.split(":", 1)[1].strip().strip("<>").split(":")[0])
            elif line and not line.startswith("|") and ":" not in line:
                names.add(line.split(":")[0])
        _closure_cache[packages] = names
    return _closure_cache[packages]
