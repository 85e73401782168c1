"""bench/campaign.py --backend slurm on a real Slurm (issue 19): scripts/slurm-local brings up a
single-node cluster in a temporary directory, the kill/resume test's campaign (combat/3m,
qmix_cadp and qmix, two seeds; 20000 steps) goes in as one job array, one task is cancelled
mid-run with scancel, `resume` submits it again, and the report and every metrics record must
equal those of the same manifest on the local backend (but for the wall-clock keys).

About 2 minutes on the 2-core development machine, so the default run skips it; it runs with
`-m slurm` or CADP_SLURM_TEST=1 (.ci/run does, after `scripts/setup --packages slurm`):

    /usr/bin/python3 -m pytest -q -s -m slurm tests/python
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

import pytest

from conftest import BIN_DIR, ROOT, wait_until
from test_campaign import CAMPAIGN, MANIFEST, NAME, assert_same_run, campaign

SLURM_LOCAL = os.path.join(ROOT, "scripts", "slurm-local")


def opted_in(config):
    marks = config.getoption("markexpr") or ""
    return os.environ.get("CADP_SLURM_TEST") == "1" or (
        "slurm" in marks and "not slurm" not in marks)


@pytest.fixture
def slurm_cluster(request, tmp_path, monkeypatch):
    """A single-node Slurm of scripts/slurm-local; SLURM_CONF names it while the test runs."""
    if not opted_in(request.config):
        pytest.skip("starts a Slurm cluster (about 2 minutes): run with -m slurm or "
                    "CADP_SLURM_TEST=1")
    missing = [c for c in ("slurmctld", "slurmd", "sbatch", "munged") if not shutil.which(c)]
    if missing:
        pytest.skip("Slurm is not installed (no %s): scripts/setup --packages slurm" %
                    ", ".join(missing))
    if os.geteuid() != 0:
        pytest.skip("scripts/slurm-local needs root (slurmd starts the jobs as their users)")
    # Not below tmp_path: the daemons' Unix sockets live in it, and their paths are short.
    cluster = pathlib.Path(tempfile.mkdtemp(prefix="cadp-slurm.", dir="/tmp"))
    started = subprocess.run([SLURM_LOCAL, "start", str(cluster)], capture_output=True,
                             text=True, timeout=120)
    try:
        assert started.returncode == 0, started.stderr
        monkeypatch.setenv("SLURM_CONF", str(cluster / "slurm.conf"))
        print(started.stderr.strip())
        print(subprocess.run(["sinfo"], capture_output=True, text=True).stdout)
        yield cluster
    finally:
        logs = cluster / "log"
        for name in sorted(os.listdir(logs)) if logs.is_dir() else []:
            if name.startswith("slurmctld"):
                with open(logs / name) as f:
                    print("%s (last lines):\n%s" % (name, "".join(f.readlines()[-15:])))
        subprocess.run([SLURM_LOCAL, "stop", str(cluster)], timeout=120)
        shutil.rmtree(cluster, ignore_errors=True)  # a start that failed leaves no slurm.conf


def squeue():
    return subprocess.run(["squeue", "-r", "-o", "%.10i %.9P %.24j %.8T %.6M %.4C %.6m %R"],
                          capture_output=True, text=True).stdout


def run_state(data_root, rid):
    try:
        with open(os.path.join(str(data_root), NAME, "runs", rid, "status.json")) as f:
            status = json.load(f)
    except (OSError, ValueError):
        return None
    ckpts = os.listdir(os.path.join(str(data_root), NAME, "runs", rid, "checkpoints"))
    return status["state"], status["t_env"], any(c.endswith(".ckpt") for c in ckpts)


def report(root, results):
    """The report of one results folder, with that folder's path taken out of the text."""
    out = root / "results.md"
    text = campaign(root, results, "report", "--out", str(out), "--png_dir", str(root / "png"))
    return text.replace(os.path.relpath(str(results), ROOT), "RESULTS")


@pytest.mark.slurm
def test_a_slurm_campaign_with_a_cancelled_task_equals_the_local_one(slurm_cluster, tmp_path):
    with open(MANIFEST) as f:
        manifest = json.load(f)
    # One learner thread on both backends (the local one would give cores / jobs), and 20000
    # steps instead of 4000 (about 1 s a run alone): a scancel takes a moment to reach the task.
    manifest["set"].update({"learner.threads": 1, "evaluation.test_interval": 1000,
                            "log_interval_t_env": 500})
    manifest.update({"t_max": 20000, "checkpoint_interval_t_env": 1000})
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(manifest))
    run_ids = ["%s-combat-3m-s%d" % (p, s) for p in manifest["presets"] for s in manifest["seeds"]]
    local, cluster = tmp_path / "local", tmp_path / "cluster"

    # The local backend's campaign beside the cluster's (the node has the same 2 cores).
    local_proc = subprocess.Popen(
        [sys.executable, CAMPAIGN, "--data_root", str(local), "--results_dir",
         str(local / "results"), "start", str(path), "--bin_dir", BIN_DIR],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = campaign(cluster, cluster / "results", "start", str(path), "--bin_dir", BIN_DIR,
                       "--backend", "slurm", "--time", "10", "--sbatch=--comment=cadp-test")
        print(out)
        assert "Submitted batch job" in out and "--array=0-3" in out and \
            "--cpus-per-task=1" in out and "--comment=cadp-test" in out, out
        with open(cluster / NAME / "campaign.json") as f:
            array = json.load(f)["slurm"]["arrays"][0]
        assert array["run_ids"] == run_ids

        def mid_way():
            for i, rid in enumerate(run_ids):
                state = run_state(cluster, rid)
                # In its first half, so that it cannot complete before the cancel reaches it.
                if state and state[0] == "RUN_STATE_RUNNING" and state[2] and \
                        0 < state[1] <= manifest["t_max"] // 2:
                    return "%s_%d" % (array["job_id"], i), rid, state[1]
            return None

        task, cancelled, t_env = wait_until(mid_way, 120, "a task mid-run with a checkpoint",
                                            interval=0.02)
        print("squeue before the cancel:\n" + squeue())
        subprocess.run(["scancel", task], check=True)
        print("scancel %s (%s at t_env %d)" % (task, cancelled, t_env))
        wait_until(lambda: task not in squeue(), 90, "the cancelled task to leave the queue")
        assert run_state(cluster, cancelled)[0] == "RUN_STATE_PAUSED"  # checkpointed on SIGTERM
        status = campaign(cluster, cluster / "results", "status", NAME)
        print(status)
        assert [line for line in status.splitlines() if line.startswith(cancelled + " ") and
                " paused " in line and task in line], status

        out = campaign(cluster, cluster / "results", "resume", NAME, "--wait", timeout=240)
        print(out)
        # Only the cancelled run went in again (the others were queued, running or done).
        assert "tasks 0=%s" % cancelled in out and out.count("Submitted batch job") == 1, out
        status = campaign(cluster, cluster / "results", "status", NAME)
        print(status)
        assert all(" done " in line for line in status.splitlines()[1:5]), status
        with open(cluster / NAME / "logs" / (cancelled + ".log")) as f:
            log = f.read()
        # The second task continued the run from the checkpoint of the cancel.
        resumed = [line for line in log.splitlines() if "RUN_STATE_PAUSED at t_env" in line]
        assert resumed and int(resumed[-1].split()[-1]) > 0, log
        assert log.count("slurm task ") == 2, log
        assert local_proc.wait(timeout=240) == 0
    finally:
        if local_proc.poll() is None:
            local_proc.kill()
            local_proc.wait()

    compared = sum(assert_same_run(local / "results" / NAME / rid,
                                   cluster / "results" / NAME / rid, rid) for rid in run_ids)
    print("equal: config.json and %d metrics values of %d runs" % (compared, len(run_ids)))
    assert compared > 500
    local_report, cluster_report = report(local, local / "results"), report(cluster,
                                                                          cluster / "results")
    print("the report of both:\n" + cluster_report)
    assert local_report == cluster_report
    assert "| QMIX |" in cluster_report and cluster_report.count("(2)") >= 4
