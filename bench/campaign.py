#!/usr/bin/env python3
"""Training campaigns (presets x scenarios x seeds) that survive interruptions, bit-exactly.

The runs are cadp-train's, N at a time; after a killed process or a machine restart `resume`
continues each from its newest checkpoint as if nothing had happened. docs/campaigns.md.

    /usr/bin/python3 bench/campaign.py start bench/campaigns/3m_kill_resume.json
    /usr/bin/python3 bench/campaign.py status 3m-kill-resume
    /usr/bin/python3 bench/campaign.py resume 3m-kill-resume      # after any interruption
    /usr/bin/python3 bench/campaign.py report                     # docs/results.md and PNGs
    /usr/bin/python3 bench/campaign.py --data_root /shared/campaigns start MANIFEST \
        --backend slurm --partition cpu --time 2-00:00:00      # one Slurm job array instead

A manifest is a JSON object:

    {"name": "3m-kill-resume",            the campaign's name (its folder, its results)
     "presets": ["qmix_cadp", "qmix"],
     "scenarios": ["combat/3m"],
     "seeds": [1, 2],
     "t_max": 4000,                        optional: a shortened budget (cadp-train --t_max)
     "set": {"learner.batch_size": 4},     optional: field overrides for every run
     "scenario_set": {"combat/3m": {...}}, optional: overrides for one scenario's runs
     "checkpoint_interval_t_env": 50000,   optional: default t_max / 20, at least 1000
     "seeds_first": true,                  optional: run seed by seed (every preset's seed 1 first)
     "jobs": 2}                            optional: runs at a time (default: see --jobs)

The campaign lives in DATA/<name>/ (DATA: --data_root, default ~/.cache/cadp-campaigns, outside
the checkout): campaign.json (the manifest, the commit, the CPU, notes), src/ and build/ (the
commit's sources, from `git archive`, and its own Release build of cadp-train, so rebuilding the
checkout's build/ never changes a campaign under way), runs/<run_id>/ (cadp-train's run folders)
and logs/. `--bin_dir DIR` uses existing binaries instead of a build of the campaign's own (tests
do this with the checkout's build/bin); the campaign then records that it did.

Every run checkpoints with its replay buffer (checkpoint.include_replay, every
checkpoint_interval_t_env steps, the newest one kept), so `resume` continues each unfinished run
from its newest checkpoint bit-exactly: the same binary, the same single learner thread, the same
RNG states and buffer. Runs go under `nice -n 19` so builds and tests keep priority. When the CPU
flags differ from the recorded ones (-march=native code rounds differently elsewhere), `resume`
rebuilds the campaign's binaries and notes a non-bit-exact resume in campaign.json and in each
affected run's notes. When a run completes, its checkpoint keeps the weights but loses the replay
buffer, and its config.json and metrics.jsonl (with run.json: preset, seed, commit, notes) are
copied to docs/results/runs/<name>/<run_id>/ of the checkout; `report` builds docs/results.md's
tables and the learning-curve PNGs from those copies alone, so it works on a fresh clone.

The paper's metric: the mean test win rate over the evaluations with t_env in
[t_max - W, t_max], mean +- std over seeds. W is 100k steps for the preset's own budget; a run
whose t_max was shortened below the preset's uses the same fraction of its budget,
W = 100k * t_max / preset t_max (resolution rescales the pruning start and the epsilon anneal by
the same factor, core/runtime/run_config.h), so a shortened run is judged over the same part of
its schedule.

With --backend slurm (docs/scale-out.md) `start` submits the runs as one Slurm job array instead
of running them here: one task per run, --cpus-per-task = the run's learner.threads, --mem from
cadp-train's memory estimate, DATA on storage every node mounts at the same path. `status` reads
squeue (and sacct where accounting is on) beside the runs' files, `status` and `resume` finish
the completed runs (as the local runner does), and `resume` submits a new array of the runs that
are neither finished nor queued, each continuing from its newest checkpoint.
"""
import argparse
import copy
import datetime
import hashlib
import json
import math
import os
import shlex
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import campaign_slurm  # noqa: E402  (bench/campaign_slurm.py, beside this file)
from server_harness import fnv1a64, read_tensor_archive  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
DEFAULT_DATA_ROOT = os.path.join(os.path.expanduser("~"), ".cache", "cadp-campaigns")
DEFAULT_RESULTS = os.path.join(ROOT, "docs", "results", "runs")
BEGIN, END = "<!-- campaign_report:begin -->", "<!-- campaign_report:end -->"
# The paper's window (mean test win rate over the evaluations in [t_max - 100k, t_max]).
PAPER_WINDOW_T_ENV = 100000
# metrics.jsonl keys that measure wall-clock speed, not training: they differ between an
# interrupted and an uninterrupted run and are left out of every bit-exactness comparison.
WALL_CLOCK_KEYS = ("env_steps_per_s", "learner_steps_per_s")
BACKBONES = {"qmix": "QMIX", "vdn": "VDN", "qplex": "QPLEX", "none": "IQL"}
# Algorithms other than the q_learner name the method themselves (learner.name; Weighted QMIX by
# its weighting), whatever mixer they hold.
METHODS = {"qtran_learner": "QTRAN", "mappo": "MAPPO"}
WQMIX_METHODS = {"WQMIX_WEIGHTING_OPTIMISTIC": "OW-QMIX", "WQMIX_WEIGHTING_CENTRAL": "CW-QMIX"}


def mixer_name(config):
    """The run's mixer: mixer.name, or mixer.kind (MIXER_KIND_QMIX) in config.json files written
    before the mixer registry."""
    mixer = config["mixer"]
    if "name" in mixer:
        return mixer["name"]
    return mixer["kind"].lower().replace("mixer_kind_", "")


def backbone_name(config):
    """The table's name of a run's value-decomposition method: the mixer's for the q_learner
    (QMIX, VDN, QPLEX, IQL), else the algorithm's (QTRAN, OW-QMIX, CW-QMIX, MAPPO)."""
    learner = config.get("learner", {})
    name = learner.get("name", "q_learner")
    if name == "max_q_learner":
        weighting = learner.get("wqmix", {}).get("weighting", "WQMIX_WEIGHTING_CENTRAL")
        return WQMIX_METHODS.get(weighting, name)
    if name in METHODS:
        return METHODS[name]
    return BACKBONES.get(mixer_name(config), mixer_name(config))


def now():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def read_json(path, default=None):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return default


def write_json(path, value):
    """Writes through a temporary file and a rename: a kill leaves the old file or the new one."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(value, f, indent=2, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_metrics(path):
    """The records of a metrics.jsonl; a line torn by a kill (the last one) is skipped."""
    out = []
    try:
        with open(path) as f:
            for line in f:
                try:
                    out.append(json.loads(line))
                except ValueError:
                    pass
    except OSError:
        pass
    return out


def cpu_fingerprint():
    """The CPU's model and feature flags: binaries built with -march=native belong to them."""
    model, flags = "", ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and not model:
                    model = value.strip()
                elif key == "flags" and not flags:
                    flags = " ".join(sorted(value.split()))
    except OSError:
        pass
    return {"model": model, "flags_sha256": hashlib.sha256(flags.encode()).hexdigest()[:16]}


def run_id_of(preset, scenario, seed):
    return "%s-%s-s%d" % (preset, scenario.replace("/", "-"), seed)


# --- the campaign folder --------------------------------------------------------------------


class Campaign:
    """DATA/<name>/: campaign.json plus the runs. Not safe for two runners at once: `start` and
    `resume` refuse while runner.pid names a live process."""

    def __init__(self, data_root, name):
        self.name = name
        self.dir = os.path.join(data_root, name)
        self.path = os.path.join(self.dir, "campaign.json")
        self.state = read_json(self.path)

    def exists(self):
        return self.state is not None

    def save(self):
        write_json(self.path, self.state)

    def run_dir(self, run_id):
        return os.path.join(self.dir, "runs", run_id)

    def bin_dir(self):
        return self.state["bin_dir"] or os.path.join(self.dir, "build", "bin")

    def note(self, text, run_ids=()):
        """A line in campaign.json's notes and in each named run's notes (copied to results)."""
        self.state.setdefault("notes", []).append({"at": now(), "note": text})
        for run_id in run_ids:
            self.state["runs"][run_id].setdefault("notes", []).append({"at": now(), "note": text})
        self.save()


def expand_manifest(manifest):
    """The runs of a manifest, in order: scenario, preset, seed; with "seeds_first", scenario,
    seed, preset, so that a campaign cut short already has every preset's first seeds."""
    pairs = [(p, s) for p in manifest["presets"] for s in manifest["seeds"]]
    if manifest.get("seeds_first"):
        pairs = [(p, s) for s in manifest["seeds"] for p in manifest["presets"]]
    runs = []
    for scenario in manifest["scenarios"]:
        for preset, seed in pairs:
            overrides = dict(manifest.get("set", {}))
            overrides.update(manifest.get("scenario_set", {}).get(scenario, {}))
            runs.append({"run_id": run_id_of(preset, scenario, int(seed)), "preset": preset,
                         "scenario": scenario, "seed": int(seed), "overrides": overrides})
    return runs


def train_command(campaign, run):
    """The cadp-train command of a run: create it, or continue it when its folder holds one."""
    train = os.path.join(campaign.bin_dir(), "cadp-train")
    base = ["nice", "-n", str(campaign.state["nice"]), train,
            "--data_dir", campaign.dir, "--run_id", run["run_id"]]
    if os.path.exists(os.path.join(campaign.run_dir(run["run_id"]), "config.json")):
        return base + ["--resume"]
    return base + create_flags(campaign.state["manifest"], run)


def create_flags(manifest, run):
    flags = ["--preset", run["preset"], "--scenario", run["scenario"], "--seed", str(run["seed"])]
    if manifest.get("t_max"):
        flags += ["--t_max", str(int(manifest["t_max"]))]
    overrides = dict(run["overrides"])
    # The campaign's own fields come last: a manifest cannot turn off what resume needs.
    overrides["checkpoint.include_replay"] = "true"
    overrides["checkpoint.interval_t_env"] = str(run["checkpoint_interval_t_env"])
    overrides["checkpoint.keep"] = "1"  # written to a temporary file and renamed: one suffices
    for path, value in overrides.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        flags += ["--set", "%s=%s" % (path, value)]
    return flags


def dry_run(bin_dir, manifest, run):
    """cadp-train --dry_run: the resolved config and the preset's (for the preset's t_max)."""
    cmd = [os.path.join(bin_dir, "cadp-train")] + create_flags(manifest, run) + ["--dry_run"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


# --- building the campaign's binaries --------------------------------------------------------


def build(campaign, log):
    """The recorded commit's sources into DATA/<name>/src (git archive: no worktree left in the
    checkout's git) and a Release build of cadp-train into DATA/<name>/build, under nice 19.
    For the Slurm backend without -march=native: the tasks run on whichever nodes Slurm picks."""
    src, out = os.path.join(campaign.dir, "src"), os.path.join(campaign.dir, "build")
    shutil.rmtree(src, ignore_errors=True)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(src)
    archive = subprocess.Popen(["git", "-C", ROOT, "archive", campaign.state["commit"]],
                               stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", src], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit("git archive %s failed" % campaign.state["commit"])
    nice = ["nice", "-n", "19"]
    with open(log, "a") as f:
        subprocess.run(nice + ["cmake", "-S", src, "-B", out, "-G", "Ninja",
                               "-DCMAKE_BUILD_TYPE=Release", "-DCADP_BUILD_TESTS=OFF",
                               "-DCADP_BUILD_BENCHMARKS=OFF"] + (
                                   ["-DCADP_NATIVE_ARCH=OFF"] if is_slurm(campaign) else []),
                       check=True, stdout=f,
                       stderr=subprocess.STDOUT)
        subprocess.run(nice + ["ninja", "-C", out, "cadp-train"], check=True, stdout=f,
                       stderr=subprocess.STDOUT)


# --- finishing a run -------------------------------------------------------------------------


def strip_replay(path):
    """Rewrites a checkpoint (core/nn/serialize.h's TensorArchive) without its replay buffer:
    the replay.* entries go, replay.included becomes 0, the checksum is recomputed. The weights,
    optimizer state and counters stay, so the finished run can still be opened, evaluated and
    exported. Returns the bytes saved."""
    with open(path, "rb") as f:
        data = f.read()
    entries = read_tensor_archive(data, verify=False)  # ValueError: not a (whole) archive
    (version,) = struct.unpack_from("<I", data, 8)
    kept = []
    for name, raw in entries:
        if name == "replay.included":
            raw = raw[:-8] + struct.pack("<q", 0)  # an int64 scalar: its 8 data bytes last
        elif name.startswith("replay."):
            continue
        kept.append(raw)
    body = b"CADPTNSR" + struct.pack("<IQ", version, len(kept)) + b"".join(kept)
    out = body + struct.pack("<Q", fnv1a64(body))
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(out)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return len(data) - len(out)


def finish_run(campaign, run_id, results_dir):
    """A completed run: its checkpoints lose the replay buffer, its record goes to results."""
    run = campaign.state["runs"][run_id]
    ckpt_dir = os.path.join(campaign.run_dir(run_id), "checkpoints")
    saved = 0
    for name in sorted(os.listdir(ckpt_dir)) if os.path.isdir(ckpt_dir) else []:
        if name.endswith(".ckpt"):
            saved += strip_replay(os.path.join(ckpt_dir, name))
    dest = os.path.join(results_dir, campaign.name, run_id)
    os.makedirs(dest, exist_ok=True)
    for name in ("config.json", "metrics.jsonl"):
        shutil.copyfile(os.path.join(campaign.run_dir(run_id), name), os.path.join(dest, name))
    record = {key: run[key] for key in ("preset", "scenario", "seed", "overrides",
                                        "preset_t_max", "window_t_env")}
    cpu, wall_s = campaign.state["cpu"]["model"], run.get("wall_s", 0.0)
    if is_slurm(campaign):
        cpu, wall_s = slurm_tasks_cpu_and_wall(campaign, run_id)
    record.update({"campaign": campaign.name, "commit": campaign.state["commit"],
                   "binaries": ("--bin_dir, not built from the commit" if campaign.state["bin_dir"]
                                else "the campaign's own build of the commit"),
                   "cpu": cpu, "notes": run.get("notes", []), "wall_s": round(wall_s, 1)})
    write_json(os.path.join(dest, "run.json"), record)
    run["finished"] = True
    campaign.save()
    return saved


# --- the runner ------------------------------------------------------------------------------


def pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run_state(campaign, run_id):
    status = read_json(os.path.join(campaign.run_dir(run_id), "status.json"), {}) or {}
    return status.get("state", "")


def pending_runs(campaign):
    """The unfinished runs in the order to run them: those already started (paused or failed,
    each holding a checkpoint and its replay buffer on disk) first, then the manifest's order.
    campaign.json keeps runs in a dict with sorted keys, so its order is not the manifest's."""
    order = [run["run_id"] for run in expand_manifest(campaign.state["manifest"])]
    unfinished = [rid for rid in order if not campaign.state["runs"][rid].get("finished")]
    started = [rid for rid in unfinished
               if os.path.exists(os.path.join(campaign.run_dir(rid), "config.json"))]
    return started + [rid for rid in unfinished if rid not in started]


def drive(campaign, jobs, results_dir):
    """Runs every unfinished run, `jobs` at a time, until all completed; returns 0 when they did.
    A run whose cadp-train exits without completing (FAILED, or a signal) is reported and left for
    the next resume."""
    pid_path = os.path.join(campaign.dir, "runner.pid")
    with open(pid_path, "w") as f:
        f.write(str(os.getpid()))
    os.makedirs(os.path.join(campaign.dir, "logs"), exist_ok=True)
    # A SIGTERM to the runner (or Ctrl-C) pauses every run with a checkpoint: cadp-train
    # checkpoints on SIGTERM and exits 0; the runner then stops without starting more.
    stopping = []

    def on_signal(signum, _):
        stopping.append(signum)
        for proc, _, _ in running:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)

    running = []  # (Popen, run_id, start time)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    pending = pending_runs(campaign)
    failed = []
    for rid in list(pending):
        # Completed before the runner could finish it (killed in between).
        if run_state(campaign, rid) == "RUN_STATE_COMPLETED":
            finish_run(campaign, rid, results_dir)
            pending.remove(rid)
    while (pending or running) and not (stopping and not running):
        while pending and len(running) < jobs and not stopping:
            rid = pending.pop(0)
            run = campaign.state["runs"][rid]
            if not os.path.exists(os.path.join(campaign.run_dir(rid), "config.json")):
                # Killed inside Run::Create: nothing of the run is usable.
                shutil.rmtree(campaign.run_dir(rid), ignore_errors=True)
            cmd = train_command(campaign, run)
            with open(os.path.join(campaign.dir, "logs", rid + ".log"), "a") as log:
                log.write("$ %s\n" % " ".join(cmd))
                log.flush()
                proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL)
            with open(os.path.join(campaign.dir, "logs", rid + ".pid"), "w") as f:
                f.write(str(proc.pid))
            running.append((proc, rid, time.time()))
        time.sleep(0.05)
        for entry in list(running):
            proc, rid, started = entry
            if proc.poll() is None:
                continue
            running.remove(entry)
            run = campaign.state["runs"][rid]
            run["wall_s"] = run.get("wall_s", 0.0) + time.time() - started
            campaign.save()
            state = run_state(campaign, rid)
            if proc.returncode == 0 and state == "RUN_STATE_COMPLETED":
                finish_run(campaign, rid, results_dir)
            elif not stopping:
                failed.append(rid)
                print("run %s ended %s (exit %s); see %s" % (
                    rid, state or "without a status", proc.returncode,
                    os.path.join(campaign.dir, "logs", rid + ".log")), flush=True)
    os.remove(pid_path)
    if stopping:
        print("campaign %s paused; continue it with: campaign.py resume %s" % (
            campaign.name, campaign.name), flush=True)
        return 0
    return 1 if failed else 0


def refuse_if_running(campaign):
    pid_path = os.path.join(campaign.dir, "runner.pid")
    try:
        pid = int(open(pid_path).read().strip())
    except (OSError, ValueError):
        pid = 0
    if pid and pid != os.getpid() and pid_alive(pid) and b"campaign" in read_cmdline(pid):
        raise SystemExit("campaign %s is running (runner pid %d)" % (campaign.name, pid))
    # A runner killed alone leaves its cadp-train children running: two writers on one run folder
    # would corrupt it.
    for rid in campaign.state["runs"]:
        try:
            child = int(open(os.path.join(campaign.dir, "logs", rid + ".pid")).read().strip())
        except (OSError, ValueError):
            continue
        if pid_alive(child) and b"cadp-train" in read_cmdline(child):
            raise SystemExit("run %s still has a live cadp-train (pid %d); stop it first "
                             "(kill -TERM %d checkpoints it)" % (rid, child, child))


def read_cmdline(pid):
    try:
        with open("/proc/%d/cmdline" % pid, "rb") as f:
            return f.read()
    except OSError:
        return b""


def default_jobs(manifest, args):
    """--jobs, else the manifest's, else from bench_training_throughput's last line when one is
    stored in DATA/throughput.txt (two runs of one thread side by side against one run with the
    default threads: the faster way to use the machine), else 1."""
    if args.jobs:
        return args.jobs
    if manifest.get("jobs"):
        return int(manifest["jobs"])
    line = ""
    try:
        with open(os.path.join(args.data_root, "throughput.txt")) as f:
            line = f.read().strip().splitlines()[-1]
    except (OSError, IndexError):
        pass
    fields = dict(kv.split("=", 1) for kv in line.split() if "=" in kv)
    try:
        return 2 if float(fields["two_runs_env_steps_per_s"]) > float(
            fields["env_steps_per_s"]) else 1
    except (KeyError, ValueError):
        return 1


# --- the Slurm backend -----------------------------------------------------------------------


def is_slurm(campaign):
    return campaign.state.get("backend", "local") == "slurm"


def slurm_job_ids(campaign):
    return [a["job_id"] for a in campaign.state["slurm"]["arrays"]]


def slurm_queue(campaign):
    """{run_id: (task, state, reason)} of the campaign's runs that squeue still lists."""
    runs = {"%s_%d" % (a["job_id"], i): rid for a in campaign.state["slurm"]["arrays"]
            for i, rid in enumerate(a["run_ids"])}
    tasks = campaign_slurm.queued_tasks(campaign.name, slurm_job_ids(campaign))
    return {runs[task]: (task, state, reason) for task, (state, reason) in tasks.items()
            if task in runs}


def slurm_tasks_cpu_and_wall(campaign, run_id):
    """The CPU models a Slurm run's tasks ran on and their summed wall time, from
    logs/<run_id>.slurm (a line per task: task, host, seconds, CPU model)."""
    cpus, wall = [], 0.0
    try:
        with open(os.path.join(campaign.dir, "logs", run_id + ".slurm")) as f:
            for line in f:
                fields = line.rstrip("\n").split(" ", 3)
                if len(fields) == 4 and fields[2].isdigit():
                    wall += int(fields[2])
                    if fields[3] not in cpus:
                        cpus.append(fields[3])
    except OSError:
        pass
    return "; ".join(cpus), wall


def slurm_collect(campaign, results_dir, queue):
    """Finishes the completed runs that no queued task holds (the local runner does this when its
    cadp-train exits): checkpoints without the replay buffer, records to results."""
    for rid, run in campaign.state["runs"].items():
        if (not run.get("finished") and rid not in queue and
                run_state(campaign, rid) == "RUN_STATE_COMPLETED"):
            finish_run(campaign, rid, results_dir)


def slurm_submit(campaign, results_dir, extra=()):
    """Finishes the completed runs, then submits one array of the runs that are neither finished,
    queued nor FAILED (cadp-train would only report those again); returns its job id, or None
    when nothing was left to submit."""
    queue = slurm_queue(campaign)
    slurm_collect(campaign, results_dir, queue)
    todo = []
    for rid in pending_runs(campaign):
        if rid in queue:
            print("run %s is queued as %s (%s): not submitted again" % (rid, queue[rid][0],
                                                                        queue[rid][1]))
        elif run_state(campaign, rid) == "RUN_STATE_FAILED":
            print("run %s FAILED: not submitted again; see %s" % (
                rid, os.path.join(campaign.dir, "logs", rid + ".log")))
        else:
            todo.append(rid)
    if not todo:
        return None
    slurm = campaign.state["slurm"]
    runs = [campaign.state["runs"][rid] for rid in todo]
    os.makedirs(os.path.join(campaign.dir, "slurm"), exist_ok=True)
    os.makedirs(os.path.join(campaign.dir, "logs"), exist_ok=True)  # sbatch --output's folder
    script = os.path.join(campaign.dir, "slurm", "array-%d.sh" % len(slurm["arrays"]))
    with open(script, "w") as f:
        f.write(campaign_slurm.batch_script(
            campaign.dir, os.path.join(campaign.bin_dir(), "cadp-train"), campaign.state["nice"],
            [(r["run_id"], create_flags(campaign.state["manifest"], r)) for r in runs]))
    os.chmod(script, 0o755)
    # One array has one size: the largest run's (a campaign per scenario sizes each its own).
    cmd = campaign_slurm.sbatch_command(
        script, campaign.name, len(runs), max(r["cpus"] for r in runs),
        max(r["mem_mb"] for r in runs), os.path.join(campaign.dir, "logs"), slurm["partition"],
        slurm["time"], list(slurm["extra"]) + list(extra), slurm["signal_s"])
    print("$ " + " ".join(shlex.quote(c) for c in cmd), flush=True)
    job = campaign_slurm.submit(cmd)
    print("Submitted batch job %s: tasks %s" % (job, ", ".join(
        "%d=%s" % (i, rid) for i, rid in enumerate(todo))), flush=True)
    slurm["arrays"].append({"job_id": job, "run_ids": todo, "script": script, "sbatch": cmd,
                            "submitted_at": now()})
    campaign.save()
    return job


def drive_slurm(campaign, results_dir, wait, extra=()):
    """slurm_submit; with `wait`, then blocks until the campaign's tasks left the queue and
    finishes what completed. Returns 0 unless it waited and a run is left unfinished."""
    job = slurm_submit(campaign, results_dir, extra)
    if not wait:
        if job:
            print("follow it with: campaign.py status %s; after the tasks end (or any "
                  "interruption): campaign.py resume %s" % (campaign.name, campaign.name))
        return 0
    campaign_slurm.wait_until_done(campaign.name, slurm_job_ids(campaign))
    slurm_collect(campaign, results_dir, {})
    left = [rid for rid, r in campaign.state["runs"].items() if not r.get("finished")]
    if left:
        print("campaign %s: %d runs unfinished (%s); continue them with: campaign.py resume %s" %
              (campaign.name, len(left), ", ".join(left), campaign.name), flush=True)
        return 1
    return 0


# --- commands --------------------------------------------------------------------------------


def cmd_start(args):
    manifest = read_json(args.manifest)
    if manifest is None:
        raise SystemExit("cannot read the manifest %s" % args.manifest)
    name = args.name or manifest.get("name")
    if not name:
        raise SystemExit("the campaign needs a name (the manifest's \"name\" or --name)")
    campaign = Campaign(args.data_root, name)
    if campaign.exists():
        raise SystemExit("campaign %s exists in %s; continue it with: campaign.py resume %s" % (
            name, campaign.dir, name))
    os.makedirs(campaign.dir, exist_ok=True)
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", args.commit], check=True,
                            capture_output=True, text=True).stdout.strip()
    bin_dir = os.path.abspath(args.bin_dir) if args.bin_dir else ""
    campaign.state = {"name": name, "manifest": manifest, "commit": commit, "bin_dir": bin_dir,
                      "cpu": cpu_fingerprint(), "nice": args.nice, "created_at": now(),
                      "runs": {}, "notes": [], "backend": args.backend}
    if args.backend == "slurm":
        campaign.state["slurm"] = {"partition": args.partition, "time": args.time,
                                   "extra": shlex.split(" ".join(args.sbatch)),
                                   "signal_s": args.signal_s, "arrays": []}
        print("the Slurm tasks read and write %s: it must be the same path on every node" %
              campaign.dir, flush=True)
    if bin_dir:
        campaign.state["notes"].append({"at": now(), "note": "binaries from --bin_dir %s, not "
                                        "built from commit %s" % (bin_dir, commit[:12])})
    else:
        print("building cadp-train at %s into %s/build" % (commit[:12], campaign.dir), flush=True)
        build(campaign, os.path.join(campaign.dir, "build.log"))
    jobs = default_jobs(manifest, args)
    for run in expand_manifest(manifest):
        # The resolved t_max and the preset's (the checkpoint fields do not change them).
        resolved = dry_run(campaign.bin_dir(), manifest, dict(run, checkpoint_interval_t_env=1))
        if "threads" in resolved["config"].get("learner", {}) and \
                "learner.threads" not in run["overrides"]:
            # Binaries whose learner runs on a pool (issue 10): the runs at a time share the
            # cores (on Slurm: each task has --cpus_per_task of its own). Set at creation, the
            # count is in config.json, so a resume uses the same one (a run is bit-reproducible
            # for a given thread count).
            run["overrides"]["learner.threads"] = (
                args.cpus_per_task if args.backend == "slurm" else
                max(1, (os.cpu_count() or 1) // jobs))
        if args.backend == "slurm":
            if "memory" not in resolved and not args.mem_mb:
                raise SystemExit("these binaries' --dry_run has no memory estimate; give --mem_mb")
            run["cpus"] = int(run["overrides"].get("learner.threads", 1))
            if run["cpus"] < 1:  # 0: the node's every hardware thread, not the task's CPUs
                raise SystemExit("%s: the Slurm backend needs learner.threads >= 1 (it is "
                                 "--cpus-per-task)" % run["run_id"])
            run["mem_mb"] = args.mem_mb or campaign_slurm.task_mem_mb(resolved["memory"])
        t_max = int(resolved["config"]["t_max"])
        preset_t_max = int(resolved["preset_config"]["t_max"])
        run.update({"t_max": t_max, "preset_t_max": preset_t_max,
                    "checkpoint_interval_t_env": int(manifest.get("checkpoint_interval_t_env")
                                                     or max(1000, t_max // 20)),
                    "window_t_env": window_t_env(t_max, preset_t_max),
                    "rescaled": resolved["rescaled"], "notes": []})
        campaign.state["runs"][run["run_id"]] = run
    campaign.state["jobs"] = jobs
    campaign.save()
    print("campaign %s: %d runs in %s" % (name, len(campaign.state["runs"]), campaign.dir),
          flush=True)
    if args.backend == "slurm":
        return drive_slurm(campaign, args.results_dir, args.wait)
    return drive(campaign, jobs, args.results_dir)


def window_t_env(t_max, preset_t_max):
    """The report's evaluation window: the paper's 100k, scaled with a shortened budget."""
    if preset_t_max <= 0 or t_max >= preset_t_max:
        return PAPER_WINDOW_T_ENV
    return max(1, int(round(PAPER_WINDOW_T_ENV * t_max / preset_t_max)))


def cmd_resume(args):
    campaign = Campaign(args.data_root, args.name)
    if not campaign.exists():
        raise SystemExit("no campaign %s in %s" % (args.name, args.data_root))
    refuse_if_running(campaign)
    cpu = cpu_fingerprint()
    unfinished = [rid for rid, r in campaign.state["runs"].items() if not r.get("finished")]
    # Slurm's tasks run on the nodes, not here: their CPUs are in logs/<run_id>.slurm.
    if cpu != campaign.state["cpu"] and not is_slurm(campaign):
        started = [rid for rid in unfinished
                   if os.path.exists(os.path.join(campaign.run_dir(rid), "config.json"))]
        text = ("CPU changed (%s -> %s, feature flags %s -> %s): %s; the runs under way "
                "continue from their checkpoints but not bit-exactly (code for other CPU "
                "features rounds differently)" % (
                    campaign.state["cpu"]["model"], cpu["model"],
                    campaign.state["cpu"]["flags_sha256"], cpu["flags_sha256"],
                    "binaries rebuilt" if not campaign.state["bin_dir"] else
                    "--bin_dir binaries kept"))
        campaign.state["cpu"] = cpu
        campaign.note(text, started)
        print(text, flush=True)
        if not campaign.state["bin_dir"]:
            build(campaign, os.path.join(campaign.dir, "build.log"))
    elif not campaign.state["bin_dir"] and not os.path.exists(
            os.path.join(campaign.bin_dir(), "cadp-train")):
        build(campaign, os.path.join(campaign.dir, "build.log"))  # a build that was cut short
    campaign.state.setdefault("resumes", []).append(
        {"at": now(), "unfinished": len(unfinished)})
    campaign.save()
    if is_slurm(campaign):
        return drive_slurm(campaign, args.results_dir, args.wait,
                           shlex.split(" ".join(args.sbatch)))
    # The start's count by default: the runs' learner threads were chosen for it.
    return drive(campaign, args.jobs or campaign.state.get("jobs") or
                 default_jobs(campaign.state["manifest"], args), args.results_dir)


def latest(records, key):
    for r in reversed(records):
        if key in r:
            return r[key]
    return None


def fmt(value, spec="%.3f"):
    return "-" if value is None else spec % value


def duration(seconds):
    if seconds < 120:
        return "%.0f s" % seconds
    if seconds < 7200:
        return "%.0f min" % (seconds / 60)
    return "%.1f h" % (seconds / 3600)


def cmd_status(args):
    campaign = Campaign(args.data_root, args.name)
    if not campaign.exists():
        raise SystemExit("no campaign %s in %s" % (args.name, args.data_root))
    rows = [("run", "state", "t_env", "t_max", "C won", "D won", "self_conf", "env steps/s",
             "ETA")]
    slurm = is_slurm(campaign)
    if slurm:
        rows[0] += ("slurm task",)
        try:
            queue = slurm_queue(campaign)
        except (campaign_slurm.SlurmError, OSError) as e:
            print("squeue failed, the tasks' states are unknown: %s" % e)
            queue = None
        else:
            slurm_collect(campaign, args.results_dir, queue)
        ended = campaign_slurm.accounted_tasks(slurm_job_ids(campaign))
        last_task = {rid: "%s_%d" % (a["job_id"], i) for a in campaign.state["slurm"]["arrays"]
                     for i, rid in enumerate(a["run_ids"])}
    for rid, run in campaign.state["runs"].items():
        records = read_metrics(os.path.join(campaign.run_dir(rid), "metrics.jsonl"))
        status = read_json(os.path.join(campaign.run_dir(rid), "status.json"), {}) or {}
        state = status.get("state", "").replace("RUN_STATE_", "").lower() or "pending"
        if slurm:
            live = queue is None or rid in queue
            task = last_task.get(rid)
            if queue and rid in queue:
                task_col = "%s %s" % (queue[rid][0], queue[rid][1].lower())
            elif task:
                task_col = "%s %s" % (task, ended.get(task, "ended").lower())
            else:
                task_col = "-"
        else:
            try:
                child = int(open(os.path.join(campaign.dir, "logs", rid + ".pid")).read().strip())
            except (OSError, ValueError):
                child = 0
            live = child and pid_alive(child) and b"cadp-train" in read_cmdline(child)
        if state == "running" and not live:
            state = "interrupted"
        if run.get("finished"):
            state = "done"
        t_env = status.get("t_env", 0)
        c = latest(records, "test_c_battle_won_mean")
        if c is None:
            c = latest(records, "test_battle_won_mean")
        speed = latest(records, "env_steps_per_s")
        eta = "-"
        if not run.get("finished") and speed:
            eta = duration(max(0, run["t_max"] - t_env) / speed)
        rows.append((rid, state, str(t_env), str(run["t_max"]), fmt(c),
                     fmt(latest(records, "test_d_battle_won_mean")),
                     fmt(latest(records, "self_confidence")), fmt(speed, "%.0f"), eta) +
                    ((task_col,) if slurm else ()))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())
    for n in campaign.state.get("notes", []):
        print("note %s: %s" % (n["at"], n["note"]))
    return 0


# --- the report ------------------------------------------------------------------------------


def load_results(results_dir, names):
    """{campaign: [run record]} from docs/results/runs/<campaign>/<run_id>/ alone."""
    out = {}
    campaigns = names or sorted(d for d in os.listdir(results_dir)
                                if os.path.isdir(os.path.join(results_dir, d)))
    for name in campaigns:
        base = os.path.join(results_dir, name)
        for rid in sorted(os.listdir(base)):
            config = read_json(os.path.join(base, rid, "config.json"))
            if config is None:
                continue
            info = read_json(os.path.join(base, rid, "run.json"), {}) or {}
            records = read_metrics(os.path.join(base, rid, "metrics.jsonl"))
            t_max = int(config["t_max"])
            window = int(info.get("window_t_env") or PAPER_WINDOW_T_ENV)
            out.setdefault(name, []).append({
                "run_id": rid, "config": config, "info": info, "records": records,
                "t_max": t_max, "window": window,
                "cadp": config["agent"]["kind"] == "AGENT_KIND_CADP",
                "backbone": backbone_name(config),
                "scenario": config["scenario"]})
    return out


def window_mean(run, key):
    """The paper's metric for one run: the mean of `key` over the evaluations in
    [t_max - W, t_max] (the last evaluation when none falls inside)."""
    lo = run["t_max"] - run["window"]
    values = [r[key] for r in run["records"] if key in r and lo <= r["t_env"] <= run["t_max"]]
    if not values:
        values = [r[key] for r in run["records"] if key in r][-1:]
    return statistics.mean(values) if values else None


def over_seeds(values):
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    std = statistics.pstdev(values) if len(values) > 1 else 0.0
    return "%.3f +- %.3f (%d)" % (statistics.mean(values), std, len(values))


def plot(runs, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, ax = plt.subplots(figsize=(7, 4))
    groups = {}
    for run in runs:
        if run["cadp"]:
            groups.setdefault((run["backbone"] + "_CADP(C)", "test_c_battle_won_mean"),
                              []).append(run)
            groups.setdefault((run["backbone"] + "_CADP(D)", "test_d_battle_won_mean"),
                              []).append(run)
        else:
            groups.setdefault((run["backbone"], "test_battle_won_mean"), []).append(run)
    for (label, key), members in sorted(groups.items()):
        # Seeds evaluate at slightly different t_env (episodes end where they end): each curve is
        # put on the union grid by linear interpolation before the mean and the band.
        curves = [[(r["t_env"], r[key]) for r in m["records"] if key in r] for m in members]
        curves = [c for c in curves if c]
        if not curves:
            continue
        grid = np.array(sorted({t for c in curves for t, _ in c}), dtype=float)
        ys = np.array([np.interp(grid, [t for t, _ in c], [v for _, v in c]) for c in curves])
        mean = ys.mean(axis=0)
        ax.plot(grid, mean, label="%s (%d seeds)" % (label, len(curves)))
        if len(curves) > 1:
            ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), alpha=0.2)
    windows = {(r["t_max"] - r["window"], r["t_max"]) for r in runs}
    if len(windows) == 1:
        lo, hi = windows.pop()
        ax.axvspan(lo, hi, color="grey", alpha=0.12, label="window of the table")
    ax.set_xlabel("t_env")
    ax.set_ylabel("test win rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def cmd_report(args):
    results = load_results(args.results_dir, args.names)
    png_dir = args.png_dir or os.path.dirname(os.path.abspath(args.results_dir))
    out_md = os.path.abspath(args.out)
    lines = [BEGIN, ""]
    for name, runs in sorted(results.items()):
        lines += ["### Campaign %s" % name, ""]
        info = runs[0]["info"]
        lines.append("Recorded from %s (commit %s). The metric: the mean test win rate over the "
                     "evaluations in [t_max - W, t_max], mean +- std over seeds (seed count in "
                     "brackets)." % (os.path.relpath(os.path.join(args.results_dir, name), ROOT),
                                     str(info.get("commit", "?"))[:12]))
        lines.append("")
        for scenario in sorted({r["scenario"] for r in runs}):
            in_scenario = [r for r in runs if r["scenario"] == scenario]
            lines += ["#### %s" % scenario, "",
                      "| backbone | backbone alone | CADP(C) | CADP(D) | CADP self_confidence "
                      "(end) | t_max | W |", "|---|---|---|---|---|---|---|"]
            for backbone in sorted({r["backbone"] for r in in_scenario}):
                mine = [r for r in in_scenario if r["backbone"] == backbone]
                base = [r for r in mine if not r["cadp"]]
                cadp = [r for r in mine if r["cadp"]]
                end_conf = [latest(r["records"], "self_confidence") for r in cadp]
                t_maxes = sorted({r["t_max"] for r in mine})
                windows = sorted({r["window"] for r in mine})
                lines.append("| %s | %s | %s | %s | %s | %s | %s |" % (
                    backbone, over_seeds([window_mean(r, "test_battle_won_mean") for r in base]),
                    over_seeds([window_mean(r, "test_c_battle_won_mean") for r in cadp]),
                    over_seeds([window_mean(r, "test_d_battle_won_mean") for r in cadp]),
                    over_seeds(end_conf), "/".join(map(str, t_maxes)),
                    "/".join(map(str, windows))))
            png = os.path.join(png_dir, "%s-%s.png" % (name, scenario.replace("/", "-")))
            os.makedirs(png_dir, exist_ok=True)
            plot(in_scenario, png, "%s: %s" % (name, scenario))
            lines += ["", "Learning curves (mean over seeds, band min..max): [%s](%s)" % (
                os.path.basename(png), os.path.relpath(png, os.path.dirname(out_md))), ""]
        notes = sorted({n["note"] for r in runs for n in r["info"].get("notes", [])})
        if notes:
            lines += ["Notes: " + "; ".join(notes), ""]
    lines.append(END)
    text = open(out_md).read() if os.path.exists(out_md) else "# Results\n"
    if BEGIN not in text:
        text = text.rstrip("\n") + "\n\n## Campaigns\n\n%s\n%s\n" % (BEGIN, END)
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    with open(out_md, "w") as f:
        f.write(head + "\n".join(lines) + tail)
    print("\n".join(lines))
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n".join(__doc__.splitlines()[2:]))
    parser.add_argument("--data_root", "--data_dir", dest="data_root", default=DEFAULT_DATA_ROOT,
                        help="where campaigns live (default %(default)s)")
    parser.add_argument("--results_dir", default=DEFAULT_RESULTS,
                        help="finished runs' copies (default docs/results/runs)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("start", help="create a campaign from a manifest and run it")
    p.add_argument("manifest")
    p.add_argument("--name", help="instead of the manifest's name")
    p.add_argument("--commit", default="HEAD", help="the commit to build (default HEAD)")
    p.add_argument("--bin_dir", help="use these binaries (e.g. build/bin, for tests) instead of "
                   "a build of the campaign's own")
    p.add_argument("--jobs", type=int, default=0, help="runs at a time")
    p.add_argument("--nice", type=int, default=19, help="niceness of the runs (default 19)")
    p.add_argument("--backend", choices=("local", "slurm"), default="local",
                   help="run here (default) or submit one Slurm job array (docs/scale-out.md)")
    slurm = p.add_argument_group("the Slurm backend")
    slurm.add_argument("--partition", default="", help="sbatch --partition")
    slurm.add_argument("--time", default="", help="sbatch --time, per task (e.g. 2-00:00:00)")
    slurm.add_argument("--cpus_per_task", type=int, default=1,
                       help="learner.threads and sbatch --cpus-per-task of every run whose "
                       "manifest does not set learner.threads (default 1)")
    slurm.add_argument("--mem_mb", type=int, default=0,
                       help="sbatch --mem instead of the estimate from cadp-train --dry_run")
    slurm.add_argument("--signal_s", type=int, default=campaign_slurm.DEFAULT_SIGNAL_S,
                       help="checkpoint and requeue this many seconds before --time runs out "
                       "(default %(default)s)")
    p = sub.add_parser("resume", help="continue every unfinished run from its newest checkpoint")
    p.add_argument("name")
    p.add_argument("--jobs", type=int, default=0)
    for p in (sub.choices["start"], p):
        p.add_argument("--sbatch", action="append", default=[], metavar="FLAGS",
                       help="extra sbatch flags (Slurm backend), e.g. --sbatch='--account=x "
                       "--qos=long'; repeatable (resume: for this submission only)")
        p.add_argument("--wait", action="store_true",
                       help="Slurm backend: wait for the tasks to leave the queue, then finish "
                       "the completed runs (exit 1 if any is left unfinished)")
    p = sub.add_parser("status", help="a table of the runs")
    p.add_argument("name")
    p = sub.add_parser("report", help="docs/results.md tables and PNGs from docs/results/runs")
    p.add_argument("names", nargs="*", help="campaigns (default: all under --results_dir)")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "results.md"))
    p.add_argument("--png_dir", help="default: the parent of --results_dir (docs/results)")
    args = parser.parse_args(argv)
    return {"start": cmd_start, "resume": cmd_resume, "status": cmd_status,
            "report": cmd_report}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
