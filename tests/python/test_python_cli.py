"""`/usr/bin/python3 -m cadp_client ...` against the real server."""
import json
import os
import subprocess
import sys

from conftest import ROOT


def cli(*args):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "clients", "python"))
    return subprocess.run([sys.executable, "-m", "cadp_client", *args], capture_output=True,
                          text=True, timeout=120, env=env)


def test_scenarios(server):
    proc = cli("--address", server.address, "scenarios", "--prefix", "matrix/")
    assert proc.returncode == 0, proc.stderr
    assert "matrix/nonmonotonic" in proc.stdout


def test_env_spec_json_matches_cadpctl_layout(server):
    proc = cli("--address", server.address, "env-spec", "matrix/climbing", "--json")
    assert proc.returncode == 0, proc.stderr
    spec = json.loads(proc.stdout)
    assert spec["name"] == "matrix/climbing"
    assert spec["spec"]["n_agents"] == 2 and spec["spec"]["episode_limit"] == 1


def test_unknown_scenario_is_an_error(server):
    proc = cli("--address", server.address, "env-spec", "matrix/nope")
    assert proc.returncode == 1 and "NOT_FOUND" in proc.stderr


def test_env_random(server):
    proc = cli("--address", server.address, "env-random", "matrix/nonmonotonic", "--episodes", "30")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("episodes=30 ")
