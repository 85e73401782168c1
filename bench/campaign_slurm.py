"""Slurm's side of bench/campaign.py --backend slurm: the job array's batch script, sbatch, and
reading squeue and sacct. No campaign state lives here (campaign.py keeps it in campaign.json);
docs/scale-out.md.

One array per submission, one task per run: task i runs the i-th run of the array's list with
cadp-train, creating it or, when its folder already holds one, continuing it from its newest
checkpoint (so a task that Slurm requeues after a preemption or a node failure continues where
its checkpoint was). SIGTERM (scancel, preemption) pauses the run with a checkpoint; the warning
before the time limit (--signal=B:USR1@S) does the same and then requeues the task, which
continues in its next allocation.
"""
import math
import shlex
import subprocess
import time

# What a task holds besides the run's buffers: the binary and its libraries, the environments,
# allocator slack (measured: a combat/3m run with a 64-episode buffer peaks at 32 MiB).
BASE_TASK_BYTES = 256 << 20
# Seconds before the time limit at which a task is told to checkpoint (sbatch --signal): writing
# a checkpoint with its replay buffer takes seconds per GB.
DEFAULT_SIGNAL_S = 120
# Slurm's names for tasks that are queued or on a node (squeue's %T); any other is over.
LIVE_STATES = ("PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "REQUEUED", "REQUEUE_FED",
               "REQUEUE_HOLD", "RESIZING", "SUSPENDED", "STAGE_OUT", "SIGNALING")


class SlurmError(RuntimeError):
    """A Slurm command failed (its command line and what it printed are in the message)."""


def task_mem_mb(memory):
    """sbatch --mem for a run, from cadp-train --dry_run's "memory" (EstimateRunMemory): the
    replay buffer three times (the live one; while a checkpoint is written, the archive's copy
    and its serialized bytes; reading one back holds as many), the learner's batch and the
    parameters once, and BASE_TASK_BYTES; in MiB, rounded up."""
    total = (3 * int(memory["replay_bytes"]) + int(memory["batch_bytes"]) +
             int(memory["parameter_bytes"]) + BASE_TASK_BYTES)
    return int(math.ceil(total / float(1 << 20)))


def batch_script(campaign_dir, train, nice, tasks):
    """The array's batch script. tasks: [(run_id, create_flags)] in task order."""
    q = shlex.quote
    cases = []
    for i, (run_id, flags) in enumerate(tasks):
        cases.append("  %d) run_id=%s\n     create=(%s) ;;" % (
            i, q(run_id), " ".join(q(f) for f in flags)))
    return """#!/bin/bash
# Written by bench/campaign.py --backend slurm: one task per run (docs/scale-out.md).
set -u
case "${SLURM_ARRAY_TASK_ID:?not a Slurm array task}" in
%(cases)s
  *) echo "no run for array task $SLURM_ARRAY_TASK_ID" >&2; exit 2 ;;
esac
campaign=%(dir)s
run_dir="$campaign/runs/$run_id"
log="$campaign/logs/$run_id.log"
task="${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
if [ -f "$run_dir/config.json" ]; then
  args=(--resume)
else
  rm -rf "$run_dir"  # killed inside Run::Create (or never started): nothing of it is usable
  args=("${create[@]}")
fi
cpu=$(grep -m1 '^model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')
echo "slurm task $task (job $SLURM_JOB_ID, restart ${SLURM_RESTART_COUNT:-0}) on $(hostname): $cpu" >>"$log"
cmd=(nice -n %(nice)d %(train)s --data_dir "$campaign" --run_id "$run_id" "${args[@]}")
echo "\\$ ${cmd[*]}" >>"$log"
start=$(date +%%s)
"${cmd[@]}" >>"$log" 2>&1 </dev/null &
child=$!
# scancel and preemption send SIGTERM to every process of the task, the time-limit warning
# (--signal=B:USR1@S) only to this shell: each reaches cadp-train as SIGTERM, which pauses the
# run with a checkpoint and exits 0.
requeue=0
signalled=0
trap 'signalled=1; kill -TERM "$child" 2>/dev/null' TERM INT
trap 'signalled=1; requeue=1; kill -TERM "$child" 2>/dev/null' USR1
wait "$child"
rc=$?
while [ "$rc" -gt 128 ] && [ "$signalled" -eq 1 ]; do  # the trap cut the wait short
  signalled=0
  wait "$child"
  rc=$?
done
echo "$task $(hostname) $(( $(date +%%s) - start )) $cpu" >>"$campaign/logs/$run_id.slurm"
if [ "$requeue" -eq 1 ] && ! grep -q RUN_STATE_COMPLETED "$run_dir/status.json" 2>/dev/null; then
  echo "time limit near: requeueing $task to continue from its checkpoint" >>"$log"
  scontrol requeue "$task"
fi
exit "$rc"
""" % {"cases": "\n".join(cases), "dir": q(campaign_dir), "nice": int(nice), "train": q(train)}


def sbatch_command(script, name, count, cpus, mem_mb, log_dir, partition="", time_limit="",
                   extra=(), signal_s=DEFAULT_SIGNAL_S):
    """The sbatch command line that submits `script` as an array of `count` tasks."""
    cmd = ["sbatch", "--parsable", "--job-name=cadp-%s" % name, "--array=0-%d" % (count - 1),
           "--nodes=1", "--ntasks=1", "--cpus-per-task=%d" % cpus, "--mem=%d" % mem_mb,
           "--requeue", "--open-mode=append", "--signal=B:USR1@%d" % signal_s,
           "--output=%s/slurm-%%A_%%a.out" % log_dir]
    if partition:
        cmd.append("--partition=%s" % partition)
    if time_limit:
        cmd.append("--time=%s" % time_limit)
    return cmd + list(extra) + [script]


def run(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SlurmError("%s: exit %d: %s" % (" ".join(cmd), done.returncode,
                                              (done.stderr or done.stdout).strip()))
    return done.stdout


def submit(cmd):
    """Runs sbatch --parsable; returns the array's job id."""
    return run(cmd).strip().split(";")[0]


def queued_tasks(name, job_ids):
    """{"<array job>_<task>": (state, reason)} of the campaign's tasks that squeue still lists
    (one line per array task: -r), for the given array job ids."""
    out = run(["squeue", "-h", "-r", "--name=cadp-%s" % name, "-o", "%i|%T|%R"])
    tasks = {}
    for line in out.splitlines():
        fields = line.strip().split("|")
        if len(fields) != 3 or "_" not in fields[0]:
            continue
        if fields[0].split("_")[0] in job_ids:
            tasks[fields[0]] = (fields[1], fields[2])
    return tasks


def accounted_tasks(job_ids):
    """{"<array job>_<task>": state} from sacct for tasks that ended (COMPLETED, FAILED, TIMEOUT,
    CANCELLED, PREEMPTED, OUT_OF_MEMORY, NODE_FAIL); {} where accounting is disabled (a cluster
    without slurmdbd, scripts/slurm-local's)."""
    if not job_ids:
        return {}
    try:
        out = run(["sacct", "-n", "-P", "-X", "-j", ",".join(job_ids), "-o", "JobID,State"])
    except (SlurmError, OSError):
        return {}
    states = {}
    for line in out.splitlines():
        fields = line.strip().split("|")
        if len(fields) == 2 and "_" in fields[0] and "[" not in fields[0]:
            states[fields[0]] = fields[1].split()[0]  # "CANCELLED by 0" -> CANCELLED
    return states


def wait_until_done(name, job_ids, poll_s=2.0, on_poll=None):
    """Blocks until squeue lists none of the campaign's tasks of these arrays."""
    while True:
        tasks = queued_tasks(name, job_ids)
        if on_poll:
            on_poll(tasks)
        if not tasks:
            return
        time.sleep(poll_s)
