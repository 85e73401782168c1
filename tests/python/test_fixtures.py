"""Data written by older code keeps loading: each folder under tests/fixtures/runs/ is a run that an
earlier commit wrote (PROVENANCE.json says which and how), interrupted after a checkpoint. Today's
cadp-train must resume it to the end; on the CPU that wrote it (-march=native and oneDNN round by
CPU) the resumed metrics must equal the uninterrupted run's, key for key, except the wall-clock
ones."""
import hashlib
import json
import os
import shutil
import subprocess

import pytest

from conftest import BIN_DIR, ROOT

FIXTURES = os.path.join(ROOT, "tests", "fixtures", "runs")
WALL_CLOCK = {"env_steps_per_s", "learner_steps_per_s"}


def cpu_fingerprint():
    model, flags = "", ""
    with open("/proc/cpuinfo") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not model:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = " ".join(sorted(value.split()))
    return {"model": model, "flags_sha256": hashlib.sha256(flags.encode()).hexdigest()[:16]}


def records(path):
    with open(path) as f:
        return [{k: v for k, v in json.loads(line).items() if k not in WALL_CLOCK}
                for line in f if line.strip()]


@pytest.mark.parametrize("run_id", sorted(os.listdir(FIXTURES)))
def test_a_run_written_by_older_code_resumes(tmp_path, run_id):
    with open(os.path.join(FIXTURES, run_id, "PROVENANCE.json")) as f:
        provenance = json.load(f)
    shutil.copytree(os.path.join(FIXTURES, run_id), tmp_path / "runs" / run_id)
    out = subprocess.run([os.path.join(BIN_DIR, "cadp-train"), "--data_dir", str(tmp_path),
                          "--run_id", run_id, "--resume"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    with open(tmp_path / "runs" / run_id / "status.json") as f:
        assert json.load(f)["state"] == "RUN_STATE_COMPLETED"
    got = records(tmp_path / "runs" / run_id / "metrics.jsonl")
    want = records(os.path.join(FIXTURES, run_id, "metrics.expected.jsonl"))
    assert [r["t_env"] for r in got] == [r["t_env"] for r in want]
    assert [sorted(r) for r in got] == [sorted(r) for r in want]
    if cpu_fingerprint() == provenance["cpu"]:
        assert got == want  # bit-exact: the same CPU as the writer's
