"""The CTest labels of docs/testing.md select their tests: each documented label selects some, and
`unit` and `learning` split the suite (gtest_discover_tests once kept only a test's first label,
so `-L unit` and `-L gradcheck` selected almost nothing)."""
import os
import re
import subprocess

import pytest

from conftest import BIN_DIR, ROOT

BUILD = os.path.dirname(BIN_DIR)
LABELS = ["unit", "learning", "gradcheck", "oracle", "behaviour", "nn", "agents", "mixers", "learners",
          "runtime", "envs", "server", "api", "client", "util", "rollout",
          "algorithms"]


def selected(*args):
    out = subprocess.run(["ctest", "--test-dir", BUILD, "-N", *args], capture_output=True,
                         text=True, check=True).stdout
    return set(re.findall(r"Test\s+#\d+: (\S+)", out))


def test_the_documented_labels_are_the_documented_ones():
    text = open(os.path.join(ROOT, "docs", "testing.md")).read()
    table = text[text.index("## CTest labels"):text.index("## What anchors")]
    documented = set(re.findall(r"`([a-z]+)`", table.split("| label | what |", 1)[1]))
    assert documented == set(LABELS)


@pytest.mark.parametrize("label", LABELS)
def test_each_label_selects_tests(label):
    assert selected("-L", "^%s$" % label), "ctest -L %s selects nothing" % label


def test_unit_and_learning_split_the_suite():
    everything, unit, learning = selected(), selected("-L", "^unit$"), selected("-L", "^learning$")
    assert len(everything) > 300
    assert unit | learning == everything
    assert not unit & learning


def test_a_test_carries_all_its_labels():
    # nn_test's gradient checks: layer, kind and unit.
    for label in ("nn", "gradcheck", "unit"):
        assert "OpsGradTest.SoftmaxLogSoftmaxLayerNorm" in selected("-L", "^%s$" % label), label
    assert "RunLearningTest.CadpOn3mWinsAndPrunesToTheIdentity" in selected("-L", "^runtime$")
