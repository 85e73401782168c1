#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpus, fuzz/corpus/<target>/, from what the tests use: valid
tensors, the run configs of the test fixtures and docs/results, a policy file exported from the
fixture run by a real server, tensor archives in the documented format, the fixture's checkpoint
and request sequences like the end-to-end tests'. Seeds are named seed-*; regression inputs
(regress-*, a finding's input) are never touched. Run it again when a format changes:

    /usr/bin/python3 fuzz/make_corpus.py [--bin_dir build/bin] [--out fuzz/corpus]

tests/python/test_fuzz_corpus.py checks that the committed seeds are what it writes today.
"""
import argparse
import glob
import io
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
from cadp_client import Client, _proto as pb  # noqa: E402
from cadp_client.tensors import from_numpy  # noqa: E402

FIXTURE = os.path.join(ROOT, "tests", "fixtures", "runs", "qplex_cadp-3m-v1")
T, E, P, TS = pb.training_pb2, pb.environment_pb2, pb.policy_pb2, pb.tensor_pb2


OUT = os.path.join(ROOT, "fuzz", "corpus")


def write(target, name, data):
    folder = os.path.join(OUT, target)
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "seed-" + name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def tensor_codec():
    tensors = {
        "float-bytes": from_numpy(np.arange(24, dtype=np.float32).reshape(2, 3, 4)),
        "float-values": TS.Tensor(dtype=TS.DTYPE_FLOAT32, shape=[1, 2],
                                  float_values=TS.FloatValues(values=[0.5, -1.0])),
        "mask-uint8": from_numpy(np.array([[1, 0, 1, 1, 0]], dtype=np.uint8)),
        "mask-int32": TS.Tensor(dtype=TS.DTYPE_INT32, shape=[3],
                                int32_values=TS.Int32Values(values=[0, 1, 1])),
        "scalar": TS.Tensor(dtype=TS.DTYPE_FLOAT32, data=struct.pack("<f", 2.0)),
        "empty": TS.Tensor(dtype=TS.DTYPE_FLOAT32, shape=[0, 4]),
    }
    for name, t in tensors.items():
        for wildcards in (0x00, 0x01, 0x80):
            write("tensor_codec", "%s-%02x" % (name, wildcards),
                  bytes([wildcards]) + t.SerializeToString())


def run_config():
    paths = sorted(glob.glob(os.path.join(ROOT, "tests", "fixtures", "runs", "*", "config.json")))
    paths += sorted(glob.glob(os.path.join(ROOT, "docs", "results", "runs", "*", "*",
                                           "config.json")))[:6]
    for k, path in enumerate(paths):
        with open(path, "rb") as f:
            write("run_config", "config-%d.json" % k, f.read())
    write("run_config", "small.json",
          '{"scenario": "combat/3m", "agent": {"kind": "cadp", "hidden_dim": 64}, '
          '"mixer": {"name": "qmix", "qmix": {"embed_dim": 32}}, "env_options": {"seed": "3"}, '
          '"t_max": 4e5, "pruning": {"alpha": 0.5}, "learner": {"threads": 0}}')
    write("run_config", "values.json",
          '[null, true, false, 1.5e-300, -0, "\\u00e9\\ud83d\\ude00", {"a": {"b": []}}]')


def archive(entries):
    """TensorArchive bytes without the checksum (core/nn/serialize.h's format)."""
    out = b"CADPTNSR" + struct.pack("<IQ", 1, len(entries))
    for name, dtype, shape, data in entries:
        out += struct.pack("<I", len(name)) + name.encode() + struct.pack("<BI", dtype, len(shape))
        out += b"".join(struct.pack("<q", d) for d in shape) + struct.pack("<Q", len(data)) + data
    return out


def fnv1a64(data):
    h = 0xcbf29ce484222325
    for c in data:
        h = ((h ^ c) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return struct.pack("<Q", h)


def tensor_archive():
    body = archive([("agent.fc1.weight", 1, [2, 3], np.arange(6, dtype="<f4").tobytes()),
                    ("adam.step", 3, [], struct.pack("<q", 7)),
                    ("lr", 2, [], struct.pack("<d", 5e-4)),
                    ("empty", 1, [0, 5], b"")])
    write("tensor_archive", "checksummed", b"\x01" + body)
    write("tensor_archive", "whole", b"\x00" + body + fnv1a64(body))
    write("tensor_archive", "torn", b"\x00" + (body + fnv1a64(body))[:40])


def checkpoint():
    with open(os.path.join(FIXTURE, "checkpoints", "355.ckpt"), "rb") as f:
        write("checkpoint", "fixture-355", f.read()[:-8])


def start_server(bin_dir, data_dir):
    proc = subprocess.Popen([os.path.join(bin_dir, "cadp-server"), "--address=127.0.0.1:0",
                             "--data_dir=" + data_dir, "--log_level=warning"],
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if "listening on" not in line:
        proc.kill()
        raise SystemExit("cadp-server did not start: %r" % line)
    return proc, line.split("listening on ")[1].split()[0]


def unary_methods():
    """(service name, method name) of every unary method, in fuzz_services.cc's order."""
    methods = []
    for module, service in ((E, "EnvironmentService"), (P, "PolicyService"),
                            (T, "TrainingService")):
        for m in module.DESCRIPTOR.services_by_name[service].methods:
            if not m.client_streaming and not m.server_streaming:
                methods.append((service, m.name))
    return methods


def calls(sequence):
    """fuzz_services' input format: per call, the method's index, a 16-bit length, the bytes."""
    index = {name: k for k, (_, name) in enumerate(unary_methods())}
    out = b""
    for name, request in sequence:
        data = request.SerializeToString(deterministic=True)  # map fields in key order
        out += struct.pack("<BH", index[name], len(data)) + data
    return out


def services_and_npz(bin_dir):
    obs = np.full((1, 3, 30), 0.5, dtype=np.float32)
    avail = np.ones((1, 3, 9), dtype=np.uint8)
    tiny = {"t_max": "600", "learner.batch_size": "4", "learner.buffer_size": "16",
            "agent.hidden_dim": "8", "agent.attention_embed_dim": "4",
            "evaluation.test_episodes": "1", "evaluation.test_interval": "300"}
    sequences = {
        "environments": [
            ("ListScenarios", E.ListScenariosRequest()),
            ("CreateEnvironments", E.CreateEnvironmentsRequest(scenario="combat/3m", count=2,
                                                               seed=1, record_frames=True)),
            ("ResetEnvironments", E.ResetEnvironmentsRequest(env_ids=["env-1", "env-2"],
                                                             seeds=[1, 2])),
            ("StepEnvironments", E.StepEnvironmentsRequest(env_ids=["env-1", "env-2"],
                                                           actions=[1] * 6, encoding=2)),
            ("GetFrames", E.GetFramesRequest(env_id="env-1")),
            ("GetEnvironmentStats", E.GetEnvironmentStatsRequest(env_ids=["env-1"])),
            ("ListEnvironments", E.ListEnvironmentsRequest()),
            ("CloseEnvironments", E.CloseEnvironmentsRequest(env_ids=["env-2"]))],
        "acting": [
            ("Act", P.ActRequest(run_id="fixture", session_id="s", observations=from_numpy(obs),
                                 avail_actions=from_numpy(avail), reset=True,
                                 return_q_values=True, return_attention=True)),
            ("Act", P.ActRequest(run_id="fixture", mode=1, session_id="s",
                                 observations=from_numpy(obs), action_selection=3,
                                 return_action_probs=True)),
            ("GetAttention", P.GetAttentionRequest(run_id="fixture", session_id="s",
                                                   observations=from_numpy(obs))),
            ("CloseSession", P.CloseSessionRequest(run_id="fixture", session_id="s")),
            ("ExportPolicy", P.ExportPolicyRequest(run_id="fixture"))],
        "acting-envs": [
            ("CreateEnvironments", E.CreateEnvironmentsRequest(scenario="combat/3m", count=1)),
            ("ResetEnvironments", E.ResetEnvironmentsRequest(env_ids=["env-1"])),
            ("Act", P.ActRequest(run_id="fixture", env_ids=["env-1"], epsilon=0.5,
                                 action_selection=1))],
        "run-files": [
            ("ListRuns", T.ListRunsRequest()),
            ("GetRun", T.GetRunRequest(run_id="fixture")),
            ("GetMetrics", T.GetMetricsRequest(run_id="fixture", since_t_env=0, limit=5)),
            ("Evaluate", T.EvaluateRequest(run_id="fixture", episodes=1, record=True)),
            ("SaveCheckpoint", T.SaveCheckpointRequest(run_id="fixture")),
            ("RestoreRun", T.RestoreRunRequest(run_id="fixture", t_env=355)),
            ("SetPhase", T.SetPhaseRequest(run_id="fixture", phase=2))],
        "lifecycle": [
            ("ListPresets", T.ListPresetsRequest()),
            ("CreateRun", T.CreateRunRequest(preset="qmix_cadp",
                                             config=T.RunConfig(scenario="combat/3m"),
                                             overrides=tiny)),
            ("StartRun", T.StartRunRequest(run_id="run-1")),
            ("PauseRun", T.PauseRunRequest(run_id="run-1")),
            ("ResumeRun", T.ResumeRunRequest(run_id="run-1")),
            ("StopRun", T.StopRunRequest(run_id="run-1")),
            ("DeleteRun", T.DeleteRunRequest(run_id="run-1"))],
        "fixture-resume": [
            ("ResumeRun", T.ResumeRunRequest(run_id="fixture")),
            ("PauseRun", T.PauseRunRequest(run_id="fixture")),
            ("DeleteRun", T.DeleteRunRequest(run_id="fixture"))],
    }
    for name, sequence in sequences.items():
        write("services", name, calls(sequence))

    # A policy file exported from the fixture run by a real server, as users get them.
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(FIXTURE, os.path.join(tmp, "runs", "fixture"))
        proc, address = start_server(bin_dir, tmp)
        try:
            with Client(address) as client:
                path = client.run("fixture").export(os.path.join(tmp, "policy.npz"))
        finally:
            proc.terminate()
            proc.wait(30)
        with open(path, "rb") as f:
            write("npz", "fixture-policy.npz", f.read())
    # Plain np.savez files of each element type, and a compressed one (UNIMPLEMENTED).
    arrays = {"f4": np.ones((2, 2), np.float32), "f8": np.zeros(3), "u1": np.arange(4, dtype=np.uint8),
              "i8": np.arange(2, dtype=np.int64), "i4": np.arange(2, dtype=np.int32)}
    for name, save in (("types.npz", np.savez), ("compressed.npz", np.savez_compressed)):
        buffer = io.BytesIO()
        save(buffer, **arrays)
        write("npz", name, buffer.getvalue())


def main():
    global OUT
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin_dir", default=os.path.join(ROOT, "build", "bin"))
    parser.add_argument("--out", default=OUT, help="the corpus folder (default fuzz/corpus)")
    args = parser.parse_args()
    OUT = args.out
    for old in glob.glob(os.path.join(OUT, "*", "seed-*")):
        os.remove(old)
    tensor_codec()
    run_config()
    tensor_archive()
    checkpoint()
    services_and_npz(args.bin_dir)
    for folder in sorted(glob.glob(os.path.join(OUT, "*"))):
        files = os.listdir(folder)
        print("%-16s %3d inputs, %7d bytes" % (os.path.basename(folder), len(files),
              sum(os.path.getsize(os.path.join(folder, f)) for f in files)))


if __name__ == "__main__":
    main()
