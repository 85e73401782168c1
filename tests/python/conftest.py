"""Fixtures for the end-to-end tests: a real build/bin/cadp-server on a free loopback port."""
import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
# CADP_BIN_DIR=build-asan/bin runs the suite against another build (a sanitizer build, say).
BIN_DIR = os.environ.get("CADP_BIN_DIR", os.path.join(ROOT, "build", "bin"))
SERVER = os.path.join(BIN_DIR, "cadp-server")
CADPCTL = os.path.join(BIN_DIR, "cadpctl")
BUF = os.path.join(ROOT, "tools", "node_modules", ".bin", "buf")


class ServerProcess:
    """A cadp-server child process; `address` is host:port of its listening socket."""

    def __init__(self, data_dir, *flags):
        self.proc = subprocess.Popen(
            [SERVER, "--address=127.0.0.1:0", "--data_dir=%s" % data_dir, "--log_level=warning",
             *flags], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()  # "cadp-server listening on 127.0.0.1:PORT (...)"
        if "listening on" not in line:
            self.proc.kill()
            raise RuntimeError("server did not start: %r %s" % (line, self.proc.stderr.read()))
        self.address = line.split("listening on ")[1].split()[0]
        self.port = int(self.address.rsplit(":", 1)[1])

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


def wait_until(predicate, timeout=10.0, interval=0.05):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return False
