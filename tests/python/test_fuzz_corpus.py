"""The fuzz targets' committed seeds (fuzz/corpus/<target>/seed-*) are what fuzz/make_corpus.py
writes from today's formats: a proto change that moves a service method, or a new archive,
checkpoint or policy-file layout, turns this red until the seeds are written again (the seeds of
fuzz_services name methods by their index, so stale seeds would silently fuzz other calls).
Policy files are compared by their arrays: np.savez stamps the time into the zip."""
import glob
import os
import subprocess

import numpy as np

from conftest import BIN_DIR, ROOT

CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def seeds(folder):
    return sorted(os.path.relpath(p, folder) for p in glob.glob(os.path.join(folder, "*", "seed-*")))


def test_the_committed_seeds_are_what_make_corpus_writes(tmp_path):
    out = tmp_path / "corpus"
    subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "fuzz", "make_corpus.py"),
                    "--bin_dir", BIN_DIR, "--out", str(out)], check=True, capture_output=True,
                   timeout=300)
    assert seeds(CORPUS) == seeds(str(out)), "run fuzz/make_corpus.py and commit fuzz/corpus"
    stale = []
    for name in seeds(CORPUS):
        committed, fresh = os.path.join(CORPUS, name), os.path.join(str(out), name)
        if name.endswith(".npz"):
            a, b = np.load(committed), np.load(fresh)
            same = sorted(a.files) == sorted(b.files) and all(
                a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]) for k in a.files)
        else:
            with open(committed, "rb") as f, open(fresh, "rb") as g:
                same = f.read() == g.read()
        if not same:
            stale.append(name)
    assert not stale, "stale seeds %s: run fuzz/make_corpus.py and commit fuzz/corpus" % stale


def test_every_target_has_seeds_and_every_seed_folder_a_target():
    with open(os.path.join(ROOT, "fuzz", "CMakeLists.txt")) as f:
        text = f.read()
    targets = sorted(line.split("cadp_fuzz(fuzz_")[1].split()[0]
                     for line in text.splitlines() if line.startswith("cadp_fuzz(fuzz_"))
    assert targets == sorted(os.listdir(CORPUS))
    assert all(glob.glob(os.path.join(CORPUS, t, "seed-*")) for t in targets)
