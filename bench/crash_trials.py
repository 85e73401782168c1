#!/usr/bin/env python3
"""Crash and disk-fault trials: kill -9 a training cadp-server at random moments (and on purpose
in the middle of checkpoint writes) and fill its disk, then check that nothing was lost or torn.

    /usr/bin/python3 bench/crash_trials.py --kill_trials 20 --disk_trials 3
    /usr/bin/python3 bench/crash_trials.py --bin_dir /work/main/build/bin --kill_trials 4 \
        --disk_trials 0 --json trials.json

Kill trials share one data dir (a temporary folder). Setup: a server (BIN_DIR/cadp-server, port
0) and three runs on combat/3m with small networks: A (qmix_cadp, checkpoints every 300 steps
with the replay buffer, about 1.3 MB each), B (qmix, every 200 steps, without it) and C (iql,
trained to its end: a COMPLETED run). Each trial waits until A and B train, then SIGKILLs the
server: every other trial at a random moment (0 to 1.5 s), the others as soon as a checkpoint's
temporary file appears, which is how a kill lands inside a checkpoint write on purpose. A trial
hit a checkpoint write when a `.ckpt.tmp` is on disk after the kill (the kill came between the
file's creation and its rename). The checks:

- as the kill left it: config.json and status.json parse; every line of metrics.jsonl and
  events.jsonl parses but for a torn last line (allowed: an append cut short; counted); every
  checkpoint is a whole TensorArchive (structure and checksum);
- after a restart on the same data dir: every run comes back; A and B PAUSED at the newest
  checkpoint on disk (t_env and latest_checkpoint_t_env), C still COMPLETED; no temporary file is
  left; every file parses whole, status.json agrees with GetRun, metrics.jsonl and GetMetrics hold
  the same records, in t_env order, none past the checkpoint; events.jsonl's sequence numbers run
  0, 1, 2, ...; then ResumeRun continues both from there (t_env grows past the checkpoint).

At the end every checkpoint of every run is loaded by the server itself (RestoreRun on each) and
the server must exit 0 on SIGTERM.

Disk trials each mount a tmpfs of --tmpfs_mb MiB (root only; unmounted afterwards whatever
happens) as the data dir, train one run (like A, a checkpoint every 300 steps, two kept) until it
has a checkpoint, then fill the disk with a file of this script's: (1) leaving 512 KiB, less than a
checkpoint, so the checkpoint write is what fails; (2) leaving nothing; (3) leaving nothing, then
SIGKILL and a restart on the full disk. The checks: the run PAUSES by itself with an error that
names the failed write and "No space left on device"; the checkpoints from before are
byte-identical and whole; no temporary file is left; the run's files parse; the server keeps
serving (health, ListRuns, GetRun, GetMetrics, environments, Act with the run's weights); a
SaveCheckpoint is RESOURCE_EXHAUSTED (not INTERNAL), and so is a CreateRun on the disk with
nothing left, which leaves no run folder behind; after
(3)'s restart the run is back, PAUSED at its checkpoint. Then the filler goes, ResumeRun continues
the run to a new checkpoint, and SIGTERM ends the server with exit 0 and whole files.

Prints one line per trial and a tally; the last line is
`kill_trials=N checkpoint_hits=H disk_trials=M failures=F`. Exit status 1 when a check failed, 2
when nothing failed but the disk trials could not mount a tmpfs, 0 otherwise. Bounded: every call
has a deadline, every wait a timeout, and --max_seconds stops starting trials.
"""
import argparse
import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
import grpc  # noqa: E402

from cadp_client import _proto as pb  # noqa: E402
from server_harness import ServerProcess, read_tensor_archive, wait_until  # noqa: E402

E, P, T = pb.environment_pb2, pb.policy_pb2, pb.training_pb2
SCENARIO = "combat/3m"
SMALL = {"agent.hidden_dim": "16", "agent.attention_embed_dim": "8", "agent.attention_heads": "2",
         "mixer.qmix.embed_dim": "8", "learner.batch_size": "8", "learner.buffer_size": "32",
         "learner.threads": "1", "log_interval_t_env": "100", "evaluation.test_interval": "1000",
         "evaluation.test_episodes": "2", "scenario": SCENARIO}
RUNS = {  # name: (preset, overrides)
    "A": ("qmix_cadp", dict(SMALL, **{"t_max": "100000000", "checkpoint.interval_t_env": "300",
                                      "checkpoint.keep": "3",
                                      "checkpoint.include_replay": "true"})),
    "B": ("qmix", dict(SMALL, **{"t_max": "100000000", "checkpoint.interval_t_env": "200",
                                 "checkpoint.keep": "3"})),
    "C": ("iql", dict(SMALL, **{"t_max": "400", "checkpoint.interval_t_env": "200"})),
}
DISK_RUN = ("qmix_cadp", dict(SMALL, **{"t_max": "100000000", "checkpoint.interval_t_env": "300",
                                        "checkpoint.keep": "2",
                                        "checkpoint.include_replay": "true"}))
# The disk trials, in turn: what is left free, whether the run checkpoints by itself (without, a
# metrics record is the write that fails), whether the server is killed and restarted on the
# full disk.
DISK_VARIANTS = {"checkpoint": (512 << 10, True, False), "log": (0, False, False),
                 "restart": (0, True, True)}
ENOSPC_TEXT = "No space left on device"
DEADLINE_S = 60.0
ACTIVE = (T.RUN_STATE_RUNNING,)


class Api:
    """The services on one channel: api(api.training, "GetRun", run_id=...) calls
    TrainingService.GetRun with a GetRunRequest of those fields under DEADLINE_S."""

    def __init__(self, address):
        self.channel = grpc.insecure_channel(address)
        self.env = pb.environment_pb2_grpc.EnvironmentServiceStub(self.channel)
        self.policy = pb.policy_pb2_grpc.PolicyServiceStub(self.channel)
        self.training = pb.training_pb2_grpc.TrainingServiceStub(self.channel)
        self.health = pb.health_pb2_grpc.HealthStub(self.channel)
        self._messages = {id(self.env): E, id(self.policy): P, id(self.training): T}

    def __call__(self, stub, rpc, **fields):
        request = getattr(self._messages[id(stub)], rpc + "Request")(**fields)
        return getattr(stub, rpc)(request, timeout=DEADLINE_S)

    def run(self, run_id):
        return self(self.training, "GetRun", run_id=run_id).run

    def code(self, stub, rpc, **fields):
        """The status code name of the call ("OK" when it succeeded)."""
        try:
            self(stub, rpc, **fields)
            return "OK"
        except grpc.RpcError as e:
            return e.code().name

    def close(self):
        self.channel.close()


class Failure(AssertionError):
    """A check that failed (the trial records it and goes on where it can); wait_until's
    timeouts are AssertionErrors too."""


def checkpoint_steps(run_dir):
    """The t_env of every complete checkpoint file, sorted."""
    out = []
    for name in os.listdir(os.path.join(run_dir, "checkpoints")):
        stem = name[:-len(".ckpt")] if name.endswith(".ckpt") else ""
        if stem.isdigit():
            out.append(int(stem))
    return sorted(out)


def temporary_files(data_dir):
    return sorted(os.path.relpath(os.path.join(d, f), data_dir)
                  for d, _, files in os.walk(data_dir) for f in files if f.endswith(".tmp"))


class ArchiveCache:
    """read_tensor_archive's verdict per (path, size, mtime): a checkpoint is checked once."""

    def __init__(self):
        self.seen = {}

    def problem(self, path):
        st = os.stat(path)
        key = (path, st.st_size, st.st_mtime_ns)
        if key not in self.seen:
            try:
                with open(path, "rb") as f:
                    read_tensor_archive(f.read())
                self.seen[key] = None
            except ValueError as e:
                self.seen[key] = str(e)
        return self.seen[key]


def read_jsonl(path, torn_tail_allowed):
    """(records, torn): the lines of a .jsonl file; a last line without its newline that does not
    parse is `torn` (allowed only as a kill left it); any other bad line raises Failure."""
    with open(path, "rb") as f:
        text = f.read().decode("utf-8", errors="replace")
    lines = text.split("\n")
    tail = lines.pop()  # "" when the file ends with a newline
    records = []
    for i, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except ValueError:
            raise Failure("%s line %d does not parse: %r" % (path, i + 1, line[:80])) from None
    torn = False
    if tail:
        try:
            json.loads(tail)
            raise Failure("%s ends without a newline after a whole record" % path)
        except ValueError:
            if not torn_tail_allowed:
                raise Failure("%s has a torn last line: %r" % (path, tail[:80])) from None
            torn = True
    return records, torn


def check_run_dir(run_dir, archives, crashed):
    """Problems with one run's files (a list of strings) and how many torn log tails it has.
    `crashed`: as a kill left it (torn log tails and temporary files allowed)."""
    problems, torn = [], 0
    for name in ("config.json", "status.json"):
        try:
            with open(os.path.join(run_dir, name)) as f:
                json.load(f)
        except (OSError, ValueError) as e:
            problems.append("%s: %s" % (name, e))
    try:
        metrics, t = read_jsonl(os.path.join(run_dir, "metrics.jsonl"), crashed)
        torn += t
        steps = [r["t_env"] for r in metrics]
        if steps != sorted(set(steps)):
            problems.append("metrics.jsonl: t_env not strictly increasing: %s" % steps[-10:])
        events, t = read_jsonl(os.path.join(run_dir, "events.jsonl"), crashed)
        torn += t
        if [e["sequence"] for e in events] != list(range(len(events))):
            problems.append("events.jsonl: sequence numbers are not 0, 1, 2, ...")
    except (OSError, Failure) as e:
        problems.append(str(e))
    for t_env in checkpoint_steps(run_dir):
        p = archives.problem(os.path.join(run_dir, "checkpoints", "%d.ckpt" % t_env))
        if p:
            problems.append("checkpoints/%d.ckpt: %s" % (t_env, p))
    if not crashed:
        problems += ["temporary file %s left" % f for f in temporary_files(run_dir)]
    return problems, torn


def check_against_server(api, run_dir, run):
    """Problems where the files of a reopened run disagree with what the server says of it."""
    problems = []
    with open(os.path.join(run_dir, "status.json")) as f:
        status = json.load(f)
    if status["state"] != T.RunState.Name(run.state) or status["t_env"] != run.t_env:
        problems.append("status.json says %s at %s, GetRun %s at %d" % (
            status["state"], status["t_env"], T.RunState.Name(run.state), run.t_env))
    metrics, _ = read_jsonl(os.path.join(run_dir, "metrics.jsonl"), False)
    points = api(api.training, "GetMetrics", run_id=run.run_id).points
    if [r["t_env"] for r in metrics] != [p.t_env for p in points]:
        problems.append("metrics.jsonl holds t_env %s, GetMetrics %s" % (
            [r["t_env"] for r in metrics][-5:], [p.t_env for p in points][-5:]))
    if metrics and metrics[-1]["t_env"] > run.t_env:
        problems.append("metrics.jsonl has a record at t_env %d past the run's %d" % (
            metrics[-1]["t_env"], run.t_env))
    return problems


def start_server(bin_dir, data_dir, log_path):
    return ServerProcess(os.path.join(bin_dir, "cadp-server"), data_dir, log_path=log_path)


def create_run(api, name_or_spec, start=True):
    preset, overrides = RUNS[name_or_spec] if isinstance(name_or_spec, str) else name_or_spec
    return api(api.training, "CreateRun", preset=preset, overrides=overrides,
               start=start).run.run_id


# --- kill trials -------------------------------------------------------------------------------


def kill_when_a_checkpoint_is_written(server, run_dirs, timeout):
    """SIGKILLs the server as soon as a checkpoint's temporary file exists; returns the seconds
    it watched, or None if none appeared in `timeout` s (it kills then anyway)."""
    ckpt_dirs = [os.path.join(d, "checkpoints") for d in run_dirs]
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        for d in ckpt_dirs:
            with os.scandir(d) as it:
                if any(e.name.endswith(".ckpt.tmp") for e in it):
                    server.kill()
                    return time.monotonic() - start
    server.kill()
    return None


def run_kill_trials(bin_dir, n, rng, log, keep, max_seconds):
    tally = {"trials": 0, "checkpoint_hits": 0, "hits_by_mode": {"checkpoint": 0, "random": 0},
             "trials_by_mode": {"checkpoint": 0, "random": 0}, "other_temporary_files": 0,
             "torn_log_tails": 0, "runs_recovered": 0, "runs_expected": 0, "failures": [],
             "checkpoints_loaded_by_server": 0}
    if n <= 0:
        return tally
    work = tempfile.mkdtemp(prefix="cadp_kill_")
    data = os.path.join(work, "data")
    archives = ArchiveCache()
    logs = [0]

    def restart():
        logs[0] += 1
        return start_server(bin_dir, data, os.path.join(work, "server%d.log" % logs[0]))

    server = restart()
    api = Api(server.address)
    started = time.monotonic()
    try:
        ids = {name: create_run(api, name) for name in RUNS}
        wait_until(lambda: api.run(ids["C"]).state == T.RUN_STATE_COMPLETED, 120,
                 "run C to complete")
        c_t_env = api.run(ids["C"]).t_env
        run_dirs = {name: os.path.join(data, "runs", rid) for name, rid in ids.items()}
        resumed_at = {"A": 0, "B": 0}
        for trial in range(n):
            if time.monotonic() - started > max_seconds:
                tally["failures"].append("stopped after %d kill trials: --max_seconds" % trial)
                break
            mode = "checkpoint" if trial % 2 == 0 else "random"
            record = {"trial": trial + 1, "mode": mode}
            try:
                # Both training runs have moved past where they resumed, each with a checkpoint.
                for name in ("A", "B"):
                    wait_until(lambda name=name: api.run(ids[name]).t_env > resumed_at[name] and
                             checkpoint_steps(run_dirs[name]), 120, "run %s to train" % name)
                api.close()
                if mode == "checkpoint":
                    watched = kill_when_a_checkpoint_is_written(
                        server, [run_dirs["A"], run_dirs["B"]], 30)
                    record["watched_s"] = watched
                else:
                    delay = rng.uniform(0.0, 1.5)
                    time.sleep(delay)
                    server.kill()
                    record["delay_s"] = delay
                # The data dir as the kill left it.
                temps = temporary_files(data)
                hit = [t for t in temps if t.endswith(".ckpt.tmp")]
                record["temporary_files"] = temps
                tally["other_temporary_files"] += len(temps) - len(hit)
                if hit:
                    tally["checkpoint_hits"] += 1
                    tally["hits_by_mode"][mode] += 1
                newest = {}
                problems = []
                for name, d in run_dirs.items():
                    p, torn = check_run_dir(d, archives, crashed=True)
                    problems += ["run %s as killed: %s" % (name, x) for x in p]
                    tally["torn_log_tails"] += torn
                    newest[name] = checkpoint_steps(d)[-1] if checkpoint_steps(d) else 0
                # Restart: everything comes back at its newest checkpoint, whole.
                server = restart()
                api = Api(server.address)
                listed = {r.run_id for r in api(api.training, "ListRuns").runs}
                tally["runs_expected"] += len(ids)
                tally["runs_recovered"] += len(listed & set(ids.values()))
                if listed != set(ids.values()):
                    problems.append("runs after the restart: %s, expected %s" % (
                        sorted(listed), sorted(ids.values())))
                for name, rid in ids.items():
                    run = api.run(rid)
                    want_state = T.RUN_STATE_COMPLETED if name == "C" else T.RUN_STATE_PAUSED
                    want_t = c_t_env if name == "C" else newest[name]
                    if run.state != want_state or run.t_env != want_t or (
                            name != "C" and run.latest_checkpoint_t_env != want_t):
                        problems.append("run %s came back %s at t_env %d (checkpoint %d), "
                                        "expected %s at %d" % (
                                            name, T.RunState.Name(run.state), run.t_env,
                                            run.latest_checkpoint_t_env,
                                            T.RunState.Name(want_state), want_t))
                    p, _ = check_run_dir(run_dirs[name], archives, crashed=False)
                    problems += ["run %s after the restart: %s" % (name, x) for x in p]
                    problems += ["run %s: %s" % (name, x)
                                 for x in check_against_server(api, run_dirs[name], run)]
                for name in ("A", "B"):
                    api(api.training, "ResumeRun", run_id=ids[name])
                    resumed_at[name] = newest[name]
                record["t_env"] = newest
                record["problems"] = problems
                tally["failures"] += ["trial %d: %s" % (trial + 1, p) for p in problems]
            except (AssertionError, grpc.RpcError, RuntimeError, OSError) as e:
                record["problems"] = [repr(e)]
                tally["failures"].append("trial %d: %r" % (trial + 1, e))
                api.close()
                if not server.alive():
                    server = restart()
                api = Api(server.address)
                for name in ("A", "B"):  # so that the next trial finds them training
                    api.code(api.training, "ResumeRun", run_id=ids[name])
            tally["trials"] += 1
            tally["trials_by_mode"][mode] += 1
            log("kill trial %2d (%-10s): %s; checkpoint write hit: %s; temporary files %s; "
                "t_env %s; %s" % (
                    trial + 1, mode, ("after %.3f s" % record["delay_s"]) if "delay_s" in record
                    else ("watched %.3f s" % record["watched_s"]) if record.get("watched_s")
                    is not None else "no checkpoint write seen",
                    "yes" if any(t.endswith(".ckpt.tmp") for t in record.get(
                        "temporary_files", [])) else "no",
                    record.get("temporary_files", []), record.get("t_env"),
                    "ok" if not record.get("problems") else "FAILED: %s" % record["problems"]))
        # Every checkpoint of every run loads in the server itself.
        for name in ("A", "B"):
            if api.run(ids[name]).state == T.RUN_STATE_RUNNING:
                api(api.training, "PauseRun", run_id=ids[name])
        for name, rid in ids.items():
            for t_env in checkpoint_steps(run_dirs[name]):
                code = api.code(api.training, "RestoreRun", run_id=rid, t_env=t_env)
                if code == "OK":
                    tally["checkpoints_loaded_by_server"] += 1
                else:
                    tally["failures"].append("run %s: RestoreRun(t_env %d) is %s" % (
                        name, t_env, code))
    except (AssertionError, grpc.RpcError, RuntimeError, OSError) as e:
        tally["failures"].append("kill trials: %r" % (e,))
    finally:
        api.close()
        code = server.terminate(timeout=30)
        if code != 0:
            tally["failures"].append("the server exited %s after SIGTERM" % code)
        if keep or tally["failures"]:
            log("kill trials' data dir and server logs kept in %s" % work)
        else:
            shutil.rmtree(work, ignore_errors=True)
    return tally


# --- disk trials -------------------------------------------------------------------------------


def mount_tmpfs(path, size_mb):
    """Mounts a tmpfs of size_mb MiB at `path`; returns None, or why it could not."""
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=%dm" % size_mb, "tmpfs", path],
                            capture_output=True, text=True, timeout=30)
    return None if result.returncode == 0 else (result.stderr.strip() or "mount failed")


def unmount(path):
    for args in (["umount", path], ["umount", "-l", path]):
        if subprocess.run(args, capture_output=True, timeout=30).returncode == 0:
            return True
    return False


def fill(path, leave):
    """Appends to `path` until the file system has `leave` bytes free (0: until ENOSPC); returns
    the bytes free then."""
    with open(path, "ab") as f:
        for chunk in (1 << 20, 1 << 16, 1 << 12, 1):
            while True:
                vfs = os.statvfs(os.path.dirname(path))
                free = vfs.f_bavail * vfs.f_frsize
                if free - chunk < leave:
                    break
                try:
                    f.write(b"\0" * chunk)
                    f.flush()
                except OSError as e:
                    if e.errno != errno.ENOSPC:
                        raise
                    break
    vfs = os.statvfs(os.path.dirname(path))
    return vfs.f_bavail * vfs.f_frsize


def serves(api, run_id):
    """Problems with the server's answers on a full disk (it must keep serving)."""
    problems = []
    try:
        status = api.health.Check(pb.health_pb2.HealthCheckRequest(), timeout=DEADLINE_S).status
        if status != pb.health_pb2.HealthCheckResponse.SERVING:
            problems.append("health %s" % status)
        if run_id not in {r.run_id for r in api(api.training, "ListRuns").runs}:
            problems.append("ListRuns lacks the run")
        if not api(api.training, "GetMetrics", run_id=run_id).points:
            problems.append("GetMetrics has no records")
        envs = api(api.env, "CreateEnvironments", scenario=SCENARIO, count=2, seed=1).env_ids
        api(api.env, "ResetEnvironments", env_ids=envs)
        act = api(api.policy, "Act", run_id=run_id, env_ids=envs, step_environments=True)
        if len(act.actions) != 6 or len(act.batch.rewards) != 2:
            problems.append("Act answered %d actions" % len(act.actions))
        api(api.env, "CloseEnvironments", env_ids=envs)
    except grpc.RpcError as e:
        problems.append("%s: %s" % (e.code().name, e.details()))
    return problems


def run_disk_trial(bin_dir, index, variant, size_mb, archives, log, keep):
    """One disk-full trial; returns (problems, notes)."""
    work = tempfile.mkdtemp(prefix="cadp_disk_")
    mnt = os.path.join(work, "tmpfs")
    os.mkdir(mnt)
    why = mount_tmpfs(mnt, size_mb)
    if why:
        shutil.rmtree(work, ignore_errors=True)
        return None, why
    problems, notes = [], {}
    server = api = None
    data = os.path.join(mnt, "data")
    leave, checkpoints_itself, restart = DISK_VARIANTS[variant]
    filler = os.path.join(mnt, "filler")
    try:
        server = start_server(bin_dir, data, os.path.join(work, "server1.log"))
        api = Api(server.address)
        preset, overrides = DISK_RUN
        if not checkpoints_itself:
            overrides = dict(overrides, **{"checkpoint.interval_t_env": "0"})
        rid = create_run(api, (preset, overrides))
        run_dir = os.path.join(data, "runs", rid)
        if not checkpoints_itself:
            wait_until(lambda: api.run(rid).t_env > 300, 120, "the run to train")
            api(api.training, "SaveCheckpoint", run_id=rid)
        wait_until(lambda: checkpoint_steps(run_dir), 120, "the run's first checkpoint")
        notes["free_after_fill"] = fill(filler, leave)
        # No checkpoint can land from now on: these must stay as they are.
        before = {t: open(os.path.join(run_dir, "checkpoints", "%d.ckpt" % t), "rb").read()
                  for t in checkpoint_steps(run_dir)}
        run = wait_until(lambda: (lambda r: r if r.state not in ACTIVE else None)(api.run(rid)),
                         120, "the run to stop running on the full disk")
        notes["paused_at"], notes["error"] = run.t_env, run.error
        if run.state != T.RUN_STATE_PAUSED:
            problems.append("the run is %s, not PAUSED: %r" % (T.RunState.Name(run.state),
                                                               run.error))
        failed_file = ".ckpt" if checkpoints_itself else "metrics.jsonl"
        if ENOSPC_TEXT not in run.error or failed_file not in run.error:
            problems.append("the run's error does not say that the %s write failed, and why: %r" %
                            (failed_file, run.error))
        for t, data_before in before.items():
            path = os.path.join(run_dir, "checkpoints", "%d.ckpt" % t)
            if not os.path.exists(path) or open(path, "rb").read() != data_before:
                problems.append("checkpoint %d changed or went on the full disk" % t)
        p, _ = check_run_dir(run_dir, archives, crashed=False)
        problems += ["on the full disk: %s" % x for x in p]
        problems += ["on the full disk: %s" % x for x in serves(api, rid)]
        # With 512 KiB left a new run's small files fit; with nothing left they do not (a removed
        # partial checkpoint gave space back: take it again).
        refused = [("SaveCheckpoint", {"run_id": rid})]
        if leave == 0:
            fill(filler, 0)
            refused.append(("CreateRun", {"preset": "iql", "overrides": {"scenario": SCENARIO}}))
        for rpc, fields in refused:
            code = api.code(api.training, rpc, **fields)
            notes[rpc] = code
            if code != "RESOURCE_EXHAUSTED":
                problems.append("%s on the full disk is %s, not RESOURCE_EXHAUSTED" % (rpc, code))
        if sorted(os.listdir(os.path.join(data, "runs"))) != [rid]:
            problems.append("run folders on the full disk: %s" % os.listdir(
                os.path.join(data, "runs")))
        if restart:
            api.close()
            server.kill()
            server = start_server(bin_dir, data, os.path.join(work, "server2.log"))
            api = Api(server.address)
            run = api.run(rid)  # NOT_FOUND: the run was lost
            newest = checkpoint_steps(run_dir)[-1]
            if run.state != T.RUN_STATE_PAUSED or run.t_env != newest:
                problems.append("after a restart on the full disk the run is %s at %d, expected "
                                "PAUSED at %d" % (T.RunState.Name(run.state), run.t_env, newest))
            problems += ["restarted on the full disk: %s" % x for x in serves(api, rid)]
            p, _ = check_run_dir(run_dir, archives, crashed=False)
            problems += ["restarted on the full disk: %s" % x for x in p]
        # Room again: the run continues, and checkpoints.
        os.remove(filler)
        last = checkpoint_steps(run_dir)[-1]
        paused_at = api.run(rid).t_env
        api(api.training, "ResumeRun", run_id=rid)
        if checkpoints_itself:
            wait_until(lambda: checkpoint_steps(run_dir)[-1] > last, 120,
                       "a checkpoint after the disk had room again")
        else:
            wait_until(lambda: api.run(rid).t_env > paused_at + 300, 120, "the run to train on")
            api(api.training, "SaveCheckpoint", run_id=rid)
        notes["resumed_to"] = checkpoint_steps(run_dir)[-1]
        if api.run(rid).error:
            problems.append("the resumed run still reports %r" % api.run(rid).error)
        api(api.training, "PauseRun", run_id=rid)
        # Every record the run logged is in metrics.jsonl, those the full disk refused included.
        problems += ["at the end: %s" % x for x in check_against_server(api, run_dir, api.run(rid))]
        api.close()
        api = None
        code = server.terminate(timeout=30)
        if code != 0:
            problems.append("the server exited %s after SIGTERM" % code)
        p, _ = check_run_dir(run_dir, archives, crashed=False)
        problems += ["at the end: %s" % x for x in p]
    except (AssertionError, grpc.RpcError, RuntimeError, OSError) as e:
        problems.append(repr(e))
    finally:
        if api is not None:
            api.close()
        if server is not None and server.alive():
            server.kill()
        if not unmount(mnt):
            problems.append("could not unmount %s" % mnt)
        if keep or problems:
            log("disk trial %d: server logs kept in %s" % (index, work))
        else:
            shutil.rmtree(work, ignore_errors=True)
    return problems, notes


def run_disk_trials(bin_dir, n, size_mb, log, keep, max_seconds):
    tally = {"trials": 0, "skipped": None, "failures": [], "by_variant": {}}
    archives = ArchiveCache()
    started = time.monotonic()
    for i in range(n):
        if time.monotonic() - started > max_seconds:
            tally["failures"].append("stopped after %d disk trials: --max_seconds" % i)
            break
        variant = list(DISK_VARIANTS)[i % len(DISK_VARIANTS)]
        problems, notes = run_disk_trial(bin_dir, i + 1, variant, size_mb, archives, log, keep)
        if problems is None:
            tally["skipped"] = "cannot mount a tmpfs: %s" % notes
            log("disk trials skipped: %s" % tally["skipped"])
            break
        tally["trials"] += 1
        tally["by_variant"].setdefault(variant, {"trials": 0, "ok": 0})
        tally["by_variant"][variant]["trials"] += 1
        tally["by_variant"][variant]["ok"] += not problems
        tally["failures"] += ["disk trial %d (%s): %s" % (i + 1, variant, p) for p in problems]
        log("disk trial %d (%-10s): %d bytes free after the fill; paused at t_env %s: %r; "
            "SaveCheckpoint %s, CreateRun %s; resumed to checkpoint %s; %s" % (
                i + 1, variant, notes.get("free_after_fill", -1), notes.get("paused_at"),
                notes.get("error"), notes.get("SaveCheckpoint"), notes.get("CreateRun"),
                notes.get("resumed_to"), "ok" if not problems else "FAILED: %s" % problems))
    return tally


def run_trials(bin_dir, kill_trials=20, disk_trials=3, seed=1, tmpfs_mb=16, keep=False,
               max_seconds=1800, log=print):
    """Runs the trials; returns the report (report["failures"] empty when every check held)."""
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally blocks
    try:
        rng = random.Random(seed)
        kill = run_kill_trials(bin_dir, kill_trials, rng, log, keep, max_seconds)
        disk = run_disk_trials(bin_dir, disk_trials, tmpfs_mb, log, keep, max_seconds)
    finally:
        signal.signal(signal.SIGTERM, previous)
    return {"kill": kill, "disk": disk, "failures": kill["failures"] + disk["failures"]}


def print_tally(report, log=print):
    k, d = report["kill"], report["disk"]
    log("kill -9 trials: %d (%d timed to checkpoint writes, %d at random moments); a checkpoint "
        "write hit in %d (%d of the timed, %d of the random); other temporary files at the kill: "
        "%d; torn log tails at the kill: %d; runs recovered %d of %d; checkpoints loaded by the "
        "server at the end: %d" % (
            k["trials"], k["trials_by_mode"]["checkpoint"], k["trials_by_mode"]["random"],
            k["checkpoint_hits"], k["hits_by_mode"]["checkpoint"], k["hits_by_mode"]["random"],
            k["other_temporary_files"], k["torn_log_tails"], k["runs_recovered"],
            k["runs_expected"], k["checkpoints_loaded_by_server"]))
    if d["skipped"]:
        log("disk-full trials: skipped (%s)" % d["skipped"])
    else:
        log("disk-full trials: %d, ok %d (%s)" % (
            d["trials"], sum(v["ok"] for v in d["by_variant"].values()),
            ", ".join("%s %d/%d" % (name, v["ok"], v["trials"])
                      for name, v in d["by_variant"].items())))
    for f in report["failures"]:
        log("FAILED: %s" % f)
    log("kill_trials=%d checkpoint_hits=%d disk_trials=%d failures=%d" % (
        k["trials"], k["checkpoint_hits"], d["trials"], len(report["failures"])))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin_dir", default=os.path.join(ROOT, "build", "bin"),
                        help="where cadp-server is (default: build/bin)")
    parser.add_argument("--kill_trials", type=int, default=20)
    parser.add_argument("--disk_trials", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1, help="of the random kill moments")
    parser.add_argument("--tmpfs_mb", type=int, default=16, help="size of each disk trial's tmpfs")
    parser.add_argument("--max_seconds", type=float, default=1800,
                        help="no new trial starts after this many seconds (per kind)")
    parser.add_argument("--json", help="also write the report as JSON to this file")
    parser.add_argument("--keep", action="store_true", help="keep data dirs and server logs")
    args = parser.parse_args()
    report = run_trials(args.bin_dir, args.kill_trials, args.disk_trials, args.seed,
                        args.tmpfs_mb, args.keep, args.max_seconds)
    print_tally(report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2, sort_keys=True)
            f.write("\n")
    if report["failures"]:
        return 1
    return 2 if args.disk_trials > 0 and report["disk"]["skipped"] else 0


if __name__ == "__main__":
    sys.exit(main())
