"""Fixtures for the end-to-end tests: a real build/bin/cadp-server on a free loopback port."""
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
# CADP_BIN_DIR=build-asan/bin runs the suite against another build (a sanitizer build, say).
BIN_DIR = os.environ.get("CADP_BIN_DIR", os.path.join(ROOT, "build", "bin"))
SERVER = os.path.join(BIN_DIR, "cadp-server")
CADPCTL = os.path.join(BIN_DIR, "cadpctl")
BUF = os.path.join(ROOT, "tools", "node_modules", ".bin", "buf")


def pytest_configure(config):
    config.addinivalue_line("markers", "container: builds and runs the image with podman "
                            "(scripts/container-test, minutes); runs only with -m container or "
                            "CADP_CONTAINER_TEST=1")
    config.addinivalue_line("markers", "slurm: a campaign on a real single-node Slurm "
                            "(scripts/slurm-local, about 2 minutes); runs only with -m slurm or "
                            "CADP_SLURM_TEST=1")
    config.addinivalue_line("markers", "learning: short real training runs (CTest's `learning` "
                            "label's counterpart: the 5-minute budget of design section 8); "
                            "-m \"not learning\" leaves them out")


class ServerProcess:
    """A cadp-server child process; `address` is host:port of its listening socket."""

    def __init__(self, data_dir, *flags, start_timeout=60):
        # stderr goes to a file: a pipe nobody reads would block the server once it filled up.
        self.log_path = str(data_dir) + ".log"
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(
                [SERVER, "--address=127.0.0.1:0", "--data_dir=%s" % data_dir,
                 "--log_level=warning", *flags], stdout=subprocess.PIPE, stderr=log, text=True)
        # "cadp-server listening on 127.0.0.1:PORT (...)", read with a deadline: a server that
        # hangs before printing it fails the test instead of blocking it.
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
        """SIGTERM and wait; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()

    def alive(self):
        return self.proc.poll() is None


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    s = ServerProcess(tmp_path_factory.mktemp("data"))
    yield s
    s.terminate()


@pytest.fixture
def fresh_server(tmp_path):
    """A server of its own, for tests that change server-wide state or stop the process."""
    servers = []

    def start(*flags):
        s = ServerProcess(tmp_path / ("data%d" % len(servers)), *flags)
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.terminate()


@pytest.fixture
def client(server):
    from cadp_client import Client
    with Client(server.address, timeout=10) as c:
        yield c


def wait_until(predicate, timeout=60.0, what="the condition", interval=0.05):
    """Polls `predicate` until it returns something truthy and returns that; after `timeout`
    seconds fails the test, naming `what` and the last value seen, instead of waiting forever.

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
