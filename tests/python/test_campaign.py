"""bench/campaign.py survives SIGKILL: a small real campaign (combat/3m, qmix_cadp and qmix, two
seeds, shortened: bench/campaigns/3m_kill_resume.json) is killed mid-way with its whole process
group, resumed, and must produce every metrics.jsonl record of an uninterrupted campaign, line for
line, in every key except the wall-clock ones (issue 10). Marked `learning` (about 20-40 s on the
2-core development machine): `-m "not learning"` leaves it out."""
import json
import os
import signal
import struct
import subprocess
import sys
import time

import pytest

from conftest import BIN_DIR, ROOT, wait_until
from server_harness import read_tensor_archive

CAMPAIGN = os.path.join(ROOT, "bench", "campaign.py")
MANIFEST = os.path.join(ROOT, "bench", "campaigns", "3m_kill_resume.json")
NAME = "3m-kill-resume"
# Keys that measure the machine's speed, not the training: the only ones allowed to differ.
WALL_CLOCK_KEYS = {"env_steps_per_s", "learner_steps_per_s"}


def campaign(data_root, results, *args, timeout=300):
    cmd = [sys.executable, CAMPAIGN, "--data_root", str(data_root), "--results_dir", str(results),
           *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, "%s\n%s\n%s" % (cmd, done.stdout, done.stderr)
    return done.stdout


def records(path):
    with open(path) as f:
        return [json.loads(line) for line in f]


def assert_same_run(a_dir, b_dir, rid):
    """Two results copies of a run hold the same config.json and the same metrics.jsonl records,
    key for key in the same order, equal in every key but the wall-clock ones; returns how many
    values were compared."""
    with open(a_dir / "config.json") as fa, open(b_dir / "config.json") as fb:
        assert json.load(fa) == json.load(fb), rid
    a, b = records(a_dir / "metrics.jsonl"), records(b_dir / "metrics.jsonl")
    assert len(a) == len(b) > 5, rid
    compared = 0
    for i, (ra, rb) in enumerate(zip(a, b)):
        assert list(ra) == list(rb), (rid, i)  # the same keys in the same order
        for key in set(ra) - WALL_CLOCK_KEYS:
            assert ra[key] == rb[key], "%s line %d: %s %r != %r" % (rid, i, key, ra[key], rb[key])
            compared += 1
    return compared


def archive_entries(path):
    """{name: raw entry bytes} of a TensorArchive (core/nn/serialize.h), its checksum verified."""
    with open(path, "rb") as f:
        return dict(read_tensor_archive(f.read()))


def run_states(data_root):
    runs = os.path.join(str(data_root), NAME, "runs")
    out = {}
    for rid in os.listdir(runs) if os.path.isdir(runs) else []:
        try:
            with open(os.path.join(runs, rid, "status.json")) as f:
                status = json.load(f)
        except (OSError, ValueError):
            continue  # being written (renamed into place) or not yet there
        ckpts = [c for c in os.listdir(os.path.join(runs, rid, "checkpoints"))
                 if c.endswith(".ckpt")]
        out[rid] = (status["state"], status["t_env"], bool(ckpts))
    return out


@pytest.mark.learning
def test_a_campaign_killed_mid_way_resumes_bit_exactly(tmp_path):
    with open(MANIFEST) as f:
        manifest = json.load(f)
    run_ids = ["%s-combat-3m-s%d" % (p, s) for p in manifest["presets"] for s in manifest["seeds"]]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    campaign(whole, whole / "results", "start", MANIFEST, "--bin_dir", BIN_DIR)

    # The same campaign, killed with SIGKILL (runner and cadp-train children: one process group)
    # once one run has completed and another is under way with a checkpoint written.
    proc = subprocess.Popen([sys.executable, CAMPAIGN, "--data_root", str(cut), "--results_dir",
                             str(cut / "results"), "start", MANIFEST, "--bin_dir", BIN_DIR],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)

    def mid_way():
        states = run_states(cut)
        done = [r for r, (s, _, _) in states.items() if s == "RUN_STATE_COMPLETED"]
        # In its first half, so that it cannot complete between this look and the kill.
        under_way = [r for r, (s, t, ckpt) in states.items()
                     if s == "RUN_STATE_RUNNING" and ckpt and 0 < t <= manifest["t_max"] // 2]
        if not (done and under_way):
            return None
        with open(cut / NAME / "logs" / (under_way[0] + ".pid")) as f:
            pid = int(f.read())
        try:
            with open("/proc/%d/stat" % pid) as f:
                niceness = int(f.read().rsplit(")", 1)[1].split()[16])  # field 19 of proc(5)
        except (OSError, ValueError, IndexError):
            return None  # it ended in between: wait for the next one
        return states, niceness

    try:
        at_kill, niceness = wait_until(mid_way, 240, "a completed run and one under way",
                                       interval=0.01)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert niceness == 19  # runs leave the CPU to builds and tests
    # Runs with a checkpoint at the kill (one that had just started may have none yet: it
    # starts again from t_env 0, which is as exact).
    interrupted = [r for r, (s, _, ckpt) in at_kill.items() if s == "RUN_STATE_RUNNING" and ckpt]
    status = campaign(cut, cut / "results", "status", NAME)
    assert "interrupted" in status, status

    campaign(cut, cut / "results", "resume", NAME)
    for rid in interrupted:
        # It continued from a checkpoint, not from t_env 0 (cadp-train --resume's first line).
        with open(cut / NAME / "logs" / (rid + ".log")) as f:
            resumed = [line for line in f if "RUN_STATE_PAUSED at t_env" in line]
        assert resumed and int(resumed[-1].split()[-1]) > 0, rid

    compared = 0
    for rid in run_ids:
        a_dir, b_dir = whole / "results" / NAME / rid, cut / "results" / NAME / rid
        a = records(a_dir / "metrics.jsonl")
        compared += assert_same_run(a_dir, b_dir, rid)
        # Tests in the last records: CADP evaluates C and D, the baseline one block.
        keys = ("test_c_battle_won_mean", "test_d_battle_won_mean") if "cadp" in rid else (
            "test_battle_won_mean",)
        assert all(any(k in r for r in a) for k in keys), rid
        # A completed run keeps its weights but no replay buffer.
        ckpt_dir = cut / NAME / "runs" / rid / "checkpoints"
        for name in os.listdir(ckpt_dir):
            entries = archive_entries(ckpt_dir / name)
            assert struct.unpack("<q", entries["replay.included"][-8:])[0] == 0
            assert not [n for n in entries if n.startswith("replay.") and n != "replay.included"]
            assert len(entries) > 20  # the parameters, optimizer state and counters
    assert compared > 500
    # The stripped checkpoint is still a valid archive: cadp-train opens the finished run.
    opened = subprocess.run([os.path.join(BIN_DIR, "cadp-train"), "--resume", "--data_dir",
                             str(cut / NAME), "--run_id", run_ids[0]],
                            capture_output=True, text=True, timeout=60)
    assert opened.returncode == 0 and "RUN_STATE_COMPLETED" in opened.stdout, opened

    # The report, from the results copies alone.
    out = tmp_path / "results.md"
    report = campaign(cut, cut / "results", "report", "--out", str(out), "--png_dir",
                      str(tmp_path / "png"))
    row = [line for line in report.splitlines() if line.startswith("| QMIX |")]
    assert len(row) == 1 and row[0].count("(2)") == 4, report  # alone, C, D, self_confidence
    assert "| 4000 | 1000 |" in row[0], row  # W = 100k * 4000 / 400000
    assert (tmp_path / "png" / "3m-kill-resume-combat-3m.png").stat().st_size > 1000
    assert "campaign_report:begin" in out.read_text()


def test_cadp_train_applies_every_repeated_set(tmp_path):
    """campaign.py passes one --set per field; absl alone kept only the last one (a run then
    silently trained without its checkpoints or sizes)."""
    out = subprocess.run([os.path.join(BIN_DIR, "cadp-train"), "--preset", "qmix", "--scenario",
                          "combat/3m", "--t_max", "4000", "--set", "learner.batch_size=4",
                          "--set=agent.hidden_dim=16,log_interval_t_env=250", "--set",
                          "checkpoint.keep=1", "--dry_run"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    resolved = json.loads(out)
    config = resolved["config"]
    assert (config["learner"]["batch_size"], config["agent"]["hidden_dim"],
            config["log_interval_t_env"], config["checkpoint"]["keep"]) == (4, 16, 250, 1)
    # The shortened t_max rescaled the preset's T and anneal (preset 400k: T 150k, anneal 50k).
    assert config["pruning"]["start_t_env"] == 1500
    assert config["exploration"]["epsilon_anneal_t_env"] == 500
    assert resolved["preset_config"]["t_max"] == 400000
    assert [f["path"] for f in resolved["rescaled"]] == [
        "pruning.start_t_env", "exploration.epsilon_anneal_t_env"]


def test_cadp_train_prints_and_stores_the_resolved_schedule(tmp_path):
    """The schedule a shortened run uses is printed before it trains and is in its config.json
    (preset 3m: T 150k and anneal 50k of 400k; t_max 400 gives 150 and 50)."""
    out = subprocess.run([os.path.join(BIN_DIR, "cadp-train"), "--preset", "qmix_cadp",
                          "--scenario", "combat/3m", "--t_max", "400", "--data_dir", str(tmp_path),
                          "--run_id", "short", "--set", "learner.batch_size=4,agent.hidden_dim=16,"
                          "evaluation.test_episodes=1,learner.buffer_size=16"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert ("schedule: pruning.start_t_env=150 exploration.epsilon_anneal_t_env=50 (rescaled to "
            "t_max 400: pruning.start_t_env=150 (preset 150000 at t_max 400000), "
            "exploration.epsilon_anneal_t_env=50 (preset 50000 at t_max 400000))") in out, out
    with open(tmp_path / "runs" / "short" / "config.json") as f:
        config = json.load(f)
    assert config["pruning"]["start_t_env"] == 150
    assert config["exploration"]["epsilon_anneal_t_env"] == 50
    assert "RUN_STATE_COMPLETED" in out


def test_seeds_first_orders_the_runs_seed_by_seed():
    """A campaign cut short after its first runs should already compare every preset: with
    "seeds_first" the runs go scenario, seed, preset (else scenario, preset, seed)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("campaign_module", CAMPAIGN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    manifest = {"presets": ["vdn", "qmix"], "scenarios": ["combat/3m"], "seeds": [1, 2]}
    order = [(r["preset"], r["seed"]) for r in module.expand_manifest(manifest)]
    assert order == [("vdn", 1), ("vdn", 2), ("qmix", 1), ("qmix", 2)]
    order = [(r["preset"], r["seed"]) for r in module.expand_manifest(dict(manifest,
                                                                           seeds_first=True))]
    assert order == [("vdn", 1), ("qmix", 1), ("vdn", 2), ("qmix", 2)]


def test_the_report_names_each_method_by_its_algorithm_or_mixer():
    """Report rows group runs by method: the mixer names the q_learner's (QMIX, VDN, QPLEX, IQL),
    the algorithm the others' (QTRAN, and Weighted QMIX by its weighting), whatever mixer they
    hold, as in the config.json files the presets write."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("campaign_module", CAMPAIGN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    name = module.backbone_name
    assert name({"mixer": {"name": "qmix"}, "learner": {"name": "q_learner"}}) == "QMIX"
    assert name({"mixer": {"kind": "MIXER_KIND_VDN"}, "learner": {}}) == "VDN"  # before issue 9
    assert name({"mixer": {"name": "qmix"}, "learner": {
        "name": "max_q_learner", "wqmix": {"weighting": "WQMIX_WEIGHTING_OPTIMISTIC"}}}) == "OW-QMIX"
    assert name({"mixer": {"name": "qmix"}, "learner": {
        "name": "max_q_learner", "wqmix": {"weighting": "WQMIX_WEIGHTING_CENTRAL"}}}) == "CW-QMIX"
    assert name({"mixer": {"name": "none"}, "learner": {"name": "qtran_learner"}}) == "QTRAN"


def test_a_resume_keeps_the_manifest_order_and_finishes_started_runs_first(tmp_path):
    """campaign.json stores its runs under sorted keys; a resume must still run seed by seed
    (not alphabetically), and first the runs that were paused with a checkpoint on disk."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("campaign_module", CAMPAIGN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    manifest = {"presets": ["vdn", "qmix"], "scenarios": ["combat/3m"], "seeds": [1, 2],
                "seeds_first": True}
    runs = {r["run_id"]: r for r in module.expand_manifest(manifest)}
    campaign = module.Campaign.__new__(module.Campaign)
    campaign.dir = str(tmp_path)
    campaign.state = {"manifest": manifest, "runs": dict(sorted(runs.items()))}
    campaign.state["runs"]["vdn-combat-3m-s1"]["finished"] = True
    started = "qmix-combat-3m-s2"
    os.makedirs(os.path.join(campaign.run_dir(started)))
    open(os.path.join(campaign.run_dir(started), "config.json"), "w").close()
    assert module.pending_runs(campaign) == [started, "qmix-combat-3m-s1", "vdn-combat-3m-s2"]


def test_cadp_train_dry_run_prints_the_memory_estimate_slurm_sizes_tasks_by():
    """--dry_run's "memory" is EstimateRunMemory's (the replay buffer exactly: combat/3m has 3
    agents, obs 30, state 48, 9 actions, 61 slots a 60-step episode, as run_test.cc checks), and
    campaign.py --backend slurm asks sbatch --mem for three buffers, the rest once and a base."""
    out = subprocess.run([os.path.join(BIN_DIR, "cadp-train"), "--preset", "qmix", "--scenario",
                          "combat/3m", "--set", "learner.buffer_size=64", "--dry_run"],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    memory = json.loads(out)["memory"]
    per_episode = 4 * (61 * 3 * 30 + 61 * 48 + 60) + (61 * 3 * 9 + 2 * 60) + 4 * (60 * 3 + 1) + 4
    assert memory["replay_bytes"] == 64 * per_episode
    assert memory["batch_bytes"] > 0 and memory["parameter_bytes"] > 0
    assert memory["total_bytes"] == (memory["replay_bytes"] + memory["batch_bytes"] +
                                     memory["parameter_bytes"])
    sys.path.insert(0, os.path.join(ROOT, "bench"))
    import campaign_slurm
    mib = 1 << 20
    assert campaign_slurm.task_mem_mb(memory) == -(-(
        3 * memory["replay_bytes"] + memory["batch_bytes"] + memory["parameter_bytes"] +
        256 * mib) // mib)
