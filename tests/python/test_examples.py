"""The Python examples against a real server (small budgets)."""
import os
import subprocess
import sys

from conftest import ROOT


def test_train_and_plot_writes_both_pngs(fresh_server, tmp_path):
    s = fresh_server()
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "python",
                                                        "train_and_plot.py"),
                           "--address", s.address, "--t_max", "3000", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    for name in ("learning_curves.png", "attention.png"):
        with open(tmp_path / name, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert "CADP(D)" in proc.stdout and "CADP(C)" in proc.stdout


def test_act_loop_runs_both_modes(fresh_server):
    s = fresh_server()
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "python", "act_loop.py"),
                           "--address", s.address], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "centralized: return" in proc.stdout and "decentralized: return" in proc.stdout
