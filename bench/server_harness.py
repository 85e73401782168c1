"""A cadp-server child process on a free loopback port, what /proc says about it, and a reader of
its checkpoint files: shared by the bench scripts (load.py, crash_trials.py, campaign.py) and the
end-to-end tests (tests/python/conftest.py).

    server = ServerProcess("build/bin/cadp-server", "/tmp/data")   # --address=127.0.0.1:0
    print(server.address, proc_status(server.pid)["Threads"])
    server.kill()                                                  # SIGKILL, waited for
"""
import collections
import os
import signal
import struct
import subprocess
import threading
import time

# Threads of a cadp-server besides its executor's --rpc_threads workers, its runs' workers and its
# WatchRun streams, measured on the 2-core machine (test_executor_load.py): 11 at start (main, the
# signal watcher, and gRPC 1.51's default-executor, resolver-executor, 2 event_engine, 2
# nexting_thread, grpc_global_timer, timer_manager, and grpcpp_sync_server for the health
# service), 11-12 idle after the first calls, and at most 13 under a burst of 256 calls. gRPC sizes
# some of those pools by core count (nexting threads cores / 2, its executor up to 2 x cores), so a
# bigger machine gets 3 more per core; 16 leaves 3 to spare on this one.
OTHER_THREADS = 16 + 3 * max(0, (os.cpu_count() or 2) - 2)


class ServerProcess:
    """A cadp-server child process; `address` is host:port of its listening socket, `pid` its
    process id. stderr goes to `log_path` (DATA_DIR.log unless given)."""

    def __init__(self, binary, data_dir, *flags, start_timeout=60, log_path=None):
        # stderr goes to a file: a pipe nobody reads would block the server once it filled up.
        self.log_path = log_path or str(data_dir).rstrip("/") + ".log"
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(
                [binary, "--address=127.0.0.1:0", "--data_dir=%s" % data_dir,
                 "--log_level=warning", *flags], stdout=subprocess.PIPE, stderr=log, text=True)
        self.pid = self.proc.pid
        # "cadp-server listening on 127.0.0.1:PORT (...)", read with a deadline: a server that
        # hangs before printing it fails instead of blocking its caller.
        lines = []
        reader = threading.Thread(target=lambda: lines.append(self.proc.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(start_timeout)
        line = lines[0] if lines else ""
        if "listening on" not in line:
            self.proc.kill()
            self.proc.wait()
            raise RuntimeError("server did not start within %d s: %r %s" % (
                start_timeout, line, self.log()))
        self.address = line.split("listening on ")[1].split()[0]
        self.port = int(self.address.rsplit(":", 1)[1])

    def log(self):
        """What the server wrote to stderr so far."""
        with open(self.log_path) as f:
            return f.read()

    def terminate(self, timeout=15):
        """SIGTERM and wait; returns the exit code (SIGKILL after `timeout` s)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()

    def kill(self):
        """SIGKILL and wait: the process ends wherever it was, as in a crash."""
        if self.proc.poll() is None:
            self.proc.kill()
        return self.proc.wait()

    def alive(self):
        return self.proc.poll() is None


def wait_until(predicate, timeout=60.0, what="the condition", interval=0.05):
    """Polls `predicate` until it returns something truthy and returns that; after `timeout`
    seconds raises AssertionError, naming `what` and the last value seen, instead of waiting
    forever.

    >>> wait_until(lambda: run.info()["t_env"] >= 300, 120, "the run to reach t_env 300")
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            last = "" if isinstance(value, bool) or value is None else " (last: %r)" % (value,)
            raise AssertionError("timed out after %g s waiting for %s%s" % (timeout, what, last))
        time.sleep(interval)


def proc_status(pid):
    """The numbers of /proc/<pid>/status: {"Threads": n, "VmRSS": kB, "VmHWM": kB, ...}."""
    out = {}
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            key, _, value = line.partition(":")
            fields = value.split()
            if fields and fields[0].isdigit():
                out[key] = int(fields[0])
    return out


def thread_count(pid):
    status = proc_status(pid)
    if "Threads" not in status:
        raise AssertionError("no Threads: line for pid %d" % pid)
    return status["Threads"]


def thread_names(pid):
    """{name: count} of the process's threads (/proc/<pid>/task/*/comm); threads that end while
    it reads are left out."""
    names = collections.Counter()
    for tid in os.listdir("/proc/%d/task" % pid):
        try:
            with open("/proc/%d/task/%s/comm" % (pid, tid)) as f:
                names[f.read().strip()] += 1
        except OSError:
            pass
    return dict(names)


def fnv1a64(data):
    """FNV-1a-64 of `data`: the checksum of a TensorArchive (core/nn/serialize.cc)."""
    h = 0xcbf29ce484222325
    for b in data:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def read_tensor_archive(data, verify=True):
    """The entries of a TensorArchive (core/nn/serialize.h; a checkpoint) as a list of
    (name, raw) in file order, raw being the entry's bytes from its name length to its data's
    end. Checks what TensorArchive::Parse checks: the magic, the version, every length against
    the buffer, no trailing bytes and, with `verify`, the checksum; raises ValueError on any of
    them (a torn or damaged file)."""
    if len(data) < 28 or data[:8] != b"CADPTNSR":
        raise ValueError("not a tensor archive (bad magic or shorter than a header)")
    version, count = struct.unpack_from("<IQ", data, 8)
    if version != 1:
        raise ValueError("tensor archive version %d" % version)
    body = len(data) - 8
    if verify and fnv1a64(memoryview(data)[:body]) != struct.unpack_from("<Q", data, body)[0]:
        raise ValueError("tensor archive checksum mismatch")
    pos, entries = 20, []
    for k in range(count):
        try:
            (name_len,) = struct.unpack_from("<I", data, pos)
            name = bytes(data[pos + 4:pos + 4 + name_len]).decode()
            p = pos + 4 + name_len
            dtype, rank = struct.unpack_from("<BI", data, p)
            dims = struct.unpack_from("<%dq" % min(rank, 8), data, p + 5)
            p += 5 + 8 * rank
            (nbytes,) = struct.unpack_from("<Q", data, p)
        except (struct.error, UnicodeDecodeError):
            raise ValueError("corrupt tensor archive at entry %d" % k) from None
        p += 8 + nbytes
        elements = 1
        for d in dims:
            elements *= d
        if (dtype not in (1, 2, 3) or rank > 8 or p > body or min(dims, default=0) < 0 or
                nbytes != elements * (4 if dtype == 1 else 8)):
            raise ValueError("corrupt tensor archive at entry %d (%s)" % (k, name))
        entries.append((name, data[pos:p]))
        pos = p
    if pos != body:
        raise ValueError("trailing bytes in tensor archive")
    return entries
