"""bench/crash_trials.py, short: two kill -9 trials (one timed to a checkpoint write, one at a
random moment) and one disk-full trial, held to the script's own checks (docs/testing.md, "Load
and crash trials"): every run comes back at its newest checkpoint, no file is torn or left
behind, and a full disk pauses the run with a clear error while the server keeps serving.

The disk-full trial mounts a tmpfs, which needs root (CAP_SYS_ADMIN): elsewhere it is skipped,
saying so. Against the server before the fixes of issue 16 (CADP_BIN_DIR=<that build>/bin) both
fail: a kill inside a checkpoint write left its .ckpt.tmp in the data dir for good, and on the
full disk the run FAILED, status.json was replaced by an empty file, SaveCheckpoint and CreateRun
answered INTERNAL and CreateRun left a run folder behind."""
import os

import pytest

import crash_trials
from conftest import BIN_DIR


def test_kill_trials_lose_no_run_and_tear_no_file():
    report = crash_trials.run_trials(BIN_DIR, kill_trials=2, disk_trials=0, seed=3)
    crash_trials.print_tally(report)
    kill = report["kill"]
    assert not report["failures"], report["failures"]
    assert kill["trials"] == 2
    assert kill["runs_recovered"] == kill["runs_expected"] == 2 * len(crash_trials.RUNS)
    assert kill["checkpoints_loaded_by_server"] >= len(crash_trials.RUNS)


def test_a_full_disk_pauses_the_run_and_the_server_keeps_serving():
    if os.geteuid() != 0:
        pytest.skip("the disk-full trial mounts a tmpfs, which needs root")
    report = crash_trials.run_trials(BIN_DIR, kill_trials=0, disk_trials=1)
    crash_trials.print_tally(report)
    if report["disk"]["skipped"]:
        pytest.skip("the disk-full trial could not run: %s" % report["disk"]["skipped"])
    assert not report["failures"], report["failures"]
    assert report["disk"]["trials"] == 1
