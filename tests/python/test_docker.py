"""The container files, checked by reading; scripts/container-test (tests/python/test_container.py,
`-m container`) builds and runs the image for real. What only reading checks quickly: every file
the Dockerfile copies exists and is in the build context, everything CMake configures from is
copied, the packages come from scripts/packages.txt, the binaries are portable, and the runtime
group provides every shared library the binaries load."""
import fnmatch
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


def build_stage_copies():
    """(source, destination) of each COPY from the context in the build stage, relative to its
    WORKDIR."""
    copies, stage = [], None
    for instruction in dockerfile_instructions():
        if instruction.startswith("FROM "):
            stage = instruction.split()[-1]
        elif instruction.startswith("COPY ") and stage == "build":
            parts = shlex.split(instruction)[1:]
            copies += [(source, parts[-1]) for source in parts[:-1]]
    return copies


def dockerignore_allows(path):
    """Whether .dockerignore (an allowlist: `*`, then `!path` lines) sends `path` to the build."""
    patterns = [line.strip() for line in open(os.path.join(ROOT, ".dockerignore"))
                if line.strip() and not line.startswith("#")]
    allowed = False
    for pattern in patterns:
        negate = pattern.startswith("!")
        pattern = pattern.lstrip("!").rstrip("/")
        parts = path.split("/")
        prefixes = ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]
        if any(fnmatch.fnmatch(prefix, pattern) or
               (pattern.startswith("**/") and fnmatch.fnmatch(parts[i - 1], pattern[3:]))
               for i, prefix in enumerate(prefixes, 1)):
            allowed = negate
    return allowed


def test_every_copied_file_exists_and_is_in_the_context():
    copies = [i for i in dockerfile_instructions() if i.startswith("COPY ")]
    assert copies
    for instruction in copies:
        parts = shlex.split(instruction)[1:]
        if parts[0].startswith("--from="):
            continue  # copies between stages
        for source in parts[:-1]:
            assert os.path.exists(os.path.join(ROOT, source)), source
            assert dockerignore_allows(source), "%s is excluded by .dockerignore" % source


def test_the_context_leaves_out_build_outputs_and_tools():
    for path in ("build/bin/cadp-server", "build-asan/CMakeCache.txt", "var/cadp/runs",
                 "tools/node_modules/.bin/buf", ".git/HEAD", "tests/python/conftest.py",
                 "clients/python/cadp_client/_gen/health_pb2.py",
                 "core/nn/__pycache__/x.pyc", "core/nn/ops_test.cc"):
        assert not dockerignore_allows(path), path
    assert dockerignore_allows("core/nn/ops_attention.cc")


def cmake_inputs(defines):
    """The paths CMakeLists.txt (recursively) reads when configured with `defines` ({"CADP_X":
    "OFF"}): every CMakeLists.txt it adds, every ${PROJECT_SOURCE_DIR}/... and every *_test.cc
    it names. A block under `if(OPTION)` counts unless OPTION is OFF in `defines`; other
    conditions count."""
    inputs = []

    def visit(folder):
        path = os.path.join(folder, "CMakeLists.txt") if folder else "CMakeLists.txt"
        inputs.append(path)
        active = []  # per open if(): whether its current branch is configured
        for line in open(os.path.join(ROOT, path)):
            code = line.split("#", 1)[0].strip()
            m = re.match(r"(if|elseif|else|endif)\s*\((.*?)\)?\s*$", code)
            if m:
                word = m.group(1)
                off = defines.get(m.group(2).strip()) == "OFF"
                if word == "if":
                    active.append(not off)
                elif word in ("elseif", "else"):
                    active[-1] = True  # may be configured: counted, to be safe
                else:
                    active.pop()
                continue
            if not all(active):
                continue
            for sub in re.findall(r"add_subdirectory\(\s*([\w./-]+)", code):
                visit(os.path.normpath(os.path.join(folder, sub)))
            inputs.extend(re.findall(r"\$\{PROJECT_SOURCE_DIR\}/([\w./-]+)", code))
            # .dockerignore leaves out unit tests: none may be built outside if(CADP_BUILD_TESTS).
            inputs.extend(os.path.join(folder, name)
                          for name in re.findall(r"[\w./-]+_test\.cc", code))
        assert not active, "unbalanced if() in " + path

    visit("")
    return inputs


def test_everything_cmake_configures_from_is_copied():
    """The configure step's inputs are all in the build stage (examples/ was not: issue 20)."""
    text = "\n".join(dockerfile_instructions())
    defines = dict(re.findall(r"-D(\w+)=(\w+)", text))
    assert defines.get("CADP_BUILD_TESTS") == "OFF" and defines.get("CADP_NATIVE_ARCH") == "OFF"
    copies = build_stage_copies()
    for source, destination in copies:  # each lands at its own path under WORKDIR
        assert destination.rstrip("/") in (source, ".") or \
            destination.rstrip("/") == os.path.dirname(source), (source, destination)
    copied = [source for source, _ in copies]
    inputs = cmake_inputs(defines)
    assert {"core/CMakeLists.txt", "server/CMakeLists.txt", "examples/cpp/CMakeLists.txt"} <= \
        set(inputs)
    assert "tests/CMakeLists.txt" not in inputs  # CADP_BUILD_TESTS=OFF
    for path in inputs:
        assert any(path == source or path.startswith(source + "/") for source in copied), \
            "CMake reads %s, which the build stage does not copy" % path
        generated = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT).returncode == 0
        assert generated or dockerignore_allows(path), \
            "CMake reads %s, which .dockerignore leaves out" % path


def test_packages_come_from_the_list_through_setup():
    groups = package_groups()
    assert {"build", "runtime", "test", "container"} <= set(groups)
    runs = [i for i in dockerfile_instructions() if i.startswith("RUN ")]
    used = re.findall(r"setup --packages (\w+)", " ".join(runs))
    assert used == ["build", "runtime"]
    assert "apt-get install" not in " ".join(runs), "install packages through scripts/setup"
    assert "tini" in groups["runtime"]


def test_both_stages_start_from_debian_slim():
    """The real run uses a local base image under this name, so only reading checks the name."""
    froms = [i for i in dockerfile_instructions() if i.startswith("FROM ")]
    assert froms == ["FROM debian:bookworm-slim AS build", "FROM debian:bookworm-slim AS runtime"]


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


ENTRYPOINT = os.path.join(ROOT, "docker", "entrypoint.sh")


def run_entrypoint(tmp_path, *args, env=None):
    """docker/entrypoint.sh with a stand-in cadp-server on PATH that prints its arguments."""
    stub = tmp_path / "cadp-server"
    stub.write_text('#!/bin/sh\necho "cadp-server $*"\n')
    stub.chmod(0o755)
    environment = {"PATH": "%s:/usr/bin:/bin" % tmp_path, **(env or {})}
    return subprocess.run(["/bin/sh", ENTRYPOINT, *args], capture_output=True, text=True,
                          env=environment, timeout=30)


def test_entrypoint_requires_a_token_file(tmp_path):
    default = ["--address=0.0.0.0:50051", "--data_dir=/var/lib/cadp"]
    refused = run_entrypoint(tmp_path, *default,
                             env={"CADP_TOKEN_FILE": str(tmp_path / "missing")})
    assert refused.returncode == 2 and refused.stdout == ""
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "refusing to start without a token file" in lines[0], lines
    assert str(tmp_path / "missing") in lines[0]

    tokens = tmp_path / "tokens"
    tokens.write_text("admin 0123456789abcdef0123\n")
    ok = run_entrypoint(tmp_path, *default, env={"CADP_TOKEN_FILE": str(tokens)})
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.split() == ["cadp-server", "--auth_token_file=%s" % tokens, *default]
    # Said out loud, the server may still run without the file.
    insecure = run_entrypoint(tmp_path, *default, "--insecure_listen",
                              env={"CADP_TOKEN_FILE": str(tmp_path / "missing")})
    assert insecure.returncode == 0 and "--auth_token_file" not in insecure.stdout


def test_image_entrypoint_and_compose_secret():
    instructions = dockerfile_instructions()
    assert 'ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/cadp-entrypoint"]' in instructions
    assert "COPY docker/entrypoint.sh /usr/local/bin/cadp-entrypoint" in instructions
    compose = open(os.path.join(ROOT, "docker", "compose.yaml")).read()
    assert re.search(r"secrets:\n\s+- cadp_tokens\n", compose)
    assert re.search(r"cadp_tokens:\n\s+file: \.\./var/cadp_tokens", compose)
