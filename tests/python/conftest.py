"""Fixtures for the end-to-end tests: a real build/bin/cadp-server on a free loopback port."""
import os
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "bench"))
import server_harness  # noqa: E402  (bench/server_harness.py: shared with the bench scripts)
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


class ServerProcess(server_harness.ServerProcess):
    """A cadp-server child process (BIN_DIR's); `address` is host:port of its listening socket.
    bench/server_harness.py has the rest (kill, pid, log)."""

    def __init__(self, data_dir, *flags, start_timeout=60):
        super().__init__(SERVER, data_dir, *flags, start_timeout=start_timeout)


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


# Polls a predicate with a deadline (bench/server_harness.py; the bench scripts use it too).
wait_until = server_harness.wait_until
