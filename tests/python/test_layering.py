"""The engine's layering (docs/architecture.md), checked on the sources: the include graph between
core/ folders follows the declared arrows and has no cycle, and core/ never includes gRPC or the
generated proto headers (the server alone speaks the wire format). Tests (*_test.cc) may use any
layer below them and are left out."""
import os
import re

from conftest import ROOT

# Each core/ folder and the core/ folders its non-test sources may include: the arrows of
# docs/architecture.md. A new arrow is a design change: add it there and here together.
ALLOWED = {
    "util": set(),
    "nn": {"util"},
    "envs": {"util"},
    "agents": {"nn", "envs", "util"},
    "mixers": {"nn", "envs", "util"},
    "learners": {"agents", "mixers", "nn", "envs", "util"},
    "rollout": {"agents", "nn", "envs", "util"},
    "algorithms": {"learners", "rollout", "agents", "mixers", "nn", "envs", "util"},
    "runtime": {"algorithms", "rollout", "learners", "agents", "mixers", "nn", "envs", "util"},
}
FORBIDDEN_IN_CORE = re.compile(r'#include\s*[<"](grpc|grpcpp|google/protobuf|cadp/v1/|[^">]*\.pb\.h)')
INCLUDE = re.compile(r'#include\s*"core/([a-z_]+)/')


def sources(folder):
    for dirpath, _, files in os.walk(folder):
        for name in files:
            if name.endswith((".h", ".cc")) and not name.endswith("_test.cc"):
                yield os.path.join(dirpath, name)


def include_graph(core_dir):
    """{folder: {included folder: first file that includes it}} over core_dir's sources."""
    graph = {}
    for folder in sorted(os.listdir(core_dir)):
        path = os.path.join(core_dir, folder)
        if not os.path.isdir(path):
            continue
        edges = graph.setdefault(folder, {})
        for source in sources(path):
            with open(source) as f:
                for line in f:
                    m = INCLUDE.match(line.strip())
                    if m and m.group(1) != folder:
                        edges.setdefault(m.group(1), os.path.relpath(source, core_dir))
    return graph


def find_cycle(graph):
    """One cycle of folders as a list (first == last), or None."""
    state = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in graph.get(node, {}):
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt] if nxt in path else [node, nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = "done"
        return None

    for node in graph:
        if node not in state:
            found = visit(node, [node])
            if found:
                return found
    return None


def test_core_folders_include_only_the_layers_below_them():
    graph = include_graph(os.path.join(ROOT, "core"))
    assert set(graph) == set(ALLOWED), "core/ folders changed: update ALLOWED and the docs"
    wrong = ["core/%s includes core/%s (%s)" % (folder, dep, source)
             for folder, edges in graph.items() for dep, source in edges.items()
             if dep not in ALLOWED[folder]]
    assert not wrong, "\n".join(wrong)
    assert find_cycle(graph) is None


def test_the_cycle_finder_names_a_cycle():
    # The check above is only as good as this: agents <-> learners was a real cycle once.
    graph = {"agents": {"learners": "a.h", "nn": "b.h"}, "learners": {"agents": "c.h"}, "nn": {}}
    assert find_cycle(graph) in (["agents", "learners", "agents"],
                                 ["learners", "agents", "learners"])
    assert find_cycle({"a": {"b": ""}, "b": {}}) is None


def test_core_never_includes_grpc_or_generated_protos():
    offenders = []
    for source in sources(os.path.join(ROOT, "core")):
        with open(source) as f:
            for number, line in enumerate(f, 1):
                if FORBIDDEN_IN_CORE.match(line.strip()):
                    offenders.append("%s:%d: %s" % (os.path.relpath(source, ROOT), number,
                                                    line.strip()))
    assert not offenders, "\n".join(offenders)
    assert FORBIDDEN_IN_CORE.match('#include "cadp/v1/training.pb.h"')
    assert FORBIDDEN_IN_CORE.match("#include <grpcpp/grpcpp.h>")
