"""Client: a numpy-first wrapper over the cadp.v1 gRPC services.

The values it returns (Batch, EnvSpec, Scenario, ...) and CadpError are defined in
cadp_client.types, Run in cadp_client.runs; `from cadp_client.client import Batch` (and the other
names that were defined here before) still works.
"""
import collections
import os
from typing import Dict, List, Optional, Sequence

import grpc
import numpy as np
from google.protobuf import json_format

from cadp_client import _proto as pb
from cadp_client.runs import Run, run_to_dict
from cadp_client.types import Batch, CadpError, DEFAULT_ADDRESS, EnvSpec, Scenario, frame_to_dict


class Environments:
    """Server-owned environments of one scenario; close them (or use `with`) when done.

    >>> with client.create_environments("matrix/penalty", count=4, seed=1) as envs:
    ...     batch = envs.reset()
    ...     batch = envs.step(np.zeros((4, envs.spec.n_agents), np.int32))
    """

    def __init__(self, client: "Client", env_ids: Sequence[str], spec: EnvSpec, scenario: str):
        self._client = client
        self.env_ids = list(env_ids)
        self.spec = spec
        self.scenario = scenario
        self._closed = False

    def __len__(self) -> int:
        return len(self.env_ids)

    def reset(self, seeds: Optional[Sequence[int]] = None) -> Batch:
        """Starts new episodes; with seeds (one per env), each env's random stream restarts."""
        r = self._client._call(self._client._env.ResetEnvironments,
                               pb.environment_pb2.ResetEnvironmentsRequest(
                                   env_ids=self.env_ids, seeds=list(seeds or [])))
        return Batch.from_proto(r.batch)

    def step(self, actions) -> Batch:
        """Steps every environment; `actions` is [B, N] (or flat B*N) integers."""
        flat = np.asarray(actions, dtype=np.int64).reshape(-1)
        r = self._client._call(self._client._env.StepEnvironments,
                               pb.environment_pb2.StepEnvironmentsRequest(
                                   env_ids=self.env_ids, actions=[int(a) for a in flat]))
        return Batch.from_proto(r.batch)

    def stats(self) -> dict:
        """Finished episodes, wins, win_rate, mean_return and steps, summed over the envs."""
        r = self._client._call(self._client._env.GetEnvironmentStats,
                               pb.environment_pb2.GetEnvironmentStatsRequest(env_ids=self.env_ids))
        t = r.total
        return {"episodes": t.episodes, "wins": t.wins, "win_rate": t.win_rate,
                "mean_return": t.mean_return, "steps": t.steps}

    def frames(self, index: int = 0) -> List[dict]:
        """Recorded frames of environment `index`'s current or last episode (record_frames)."""
        r = self._client._call(self._client._env.GetFrames,
                               pb.environment_pb2.GetFramesRequest(env_id=self.env_ids[index]))
        return [frame_to_dict(f) for f in r.frames]

    def close(self) -> None:
        if not self._closed:
            self._client._call(self._client._env.CloseEnvironments,
                               pb.environment_pb2.CloseEnvironmentsRequest(env_ids=self.env_ids))
            self._closed = True

    def __enter__(self) -> "Environments":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _CallDetails(collections.namedtuple(
        "_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready",
                         "compression")), grpc.ClientCallDetails):
    pass


class _BearerToken(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor,
                   grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor):
    """Adds `authorization: Bearer <token>` to every call, over plain and TLS channels alike
    (grpc's call credentials would need TLS)."""

    def __init__(self, token: str):
        self._metadata = ("authorization", "Bearer " + token)

    def _details(self, d):
        return _CallDetails(d.method, d.timeout, list(d.metadata or []) + [self._metadata],
                            d.credentials, d.wait_for_ready, d.compression)

    def intercept_unary_unary(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_unary_stream(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_stream_unary(self, continuation, details, requests):
        return continuation(self._details(details), requests)

    def intercept_stream_stream(self, continuation, details, requests):
        return continuation(self._details(details), requests)


def _read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


class Client:
    """A connection to a cadp-server. Every call has a deadline (`timeout` seconds).

    With `ca_file` (the PEM CA that signed the server's certificate) it connects over TLS, with
    `cert_file` and `key_file` it presents a client certificate (a server with --tls_client_ca);
    `token` (default: the CADP_TOKEN environment variable) goes with every call as
    `authorization: Bearer <token>`.

    >>> with Client("127.0.0.1:50051") as client:
    ...     print([s.name for s in client.scenarios("matrix/")])
    >>> with Client("cadp.example.org:50051", ca_file="ca.pem", token="3f9c...") as client:
    ...     print(client.runs())
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, timeout: float = 10.0,
                 max_message_bytes: int = 64 << 20, ca_file: Optional[str] = None,
                 cert_file: Optional[str] = None, key_file: Optional[str] = None,
                 token: Optional[str] = None):
        self.address = address
        self.timeout = timeout
        options = [("grpc.max_receive_message_length", max_message_bytes),
                   ("grpc.max_send_message_length", max_message_bytes)]
        if bool(cert_file) != bool(key_file):
            raise ValueError("cert_file and key_file go together")
        if ca_file:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_read(ca_file),
                private_key=_read(key_file) if key_file else None,
                certificate_chain=_read(cert_file) if cert_file else None)
            self._channel = grpc.secure_channel(address, credentials, options=options)
        elif cert_file:
            raise ValueError("a client certificate needs ca_file (TLS)")
        else:
            self._channel = grpc.insecure_channel(address, options=options)
        token = token or os.environ.get("CADP_TOKEN")
        if token:
            self._channel = grpc.intercept_channel(self._channel, _BearerToken(token))
        self._env = pb.environment_pb2_grpc.EnvironmentServiceStub(self._channel)
        self._policy = pb.policy_pb2_grpc.PolicyServiceStub(self._channel)
        self._training = pb.training_pb2_grpc.TrainingServiceStub(self._channel)
        self._health = pb.health_pb2_grpc.HealthStub(self._channel)

    def _call(self, method, request, timeout: Optional[float] = None):
        try:
            return method(request, timeout=self.timeout if timeout is None else timeout)
        except grpc.RpcError as e:
            raise CadpError.from_rpc_error(e) from None

    def health(self, service: str = "") -> str:
        """"SERVING", "NOT_SERVING", ... for the server (or one service)."""
        r = self._call(self._health.Check, pb.health_pb2.HealthCheckRequest(service=service))
        return pb.health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)

    def scenarios(self, prefix: str = "") -> List[Scenario]:
        """The registered scenarios (optionally those whose name starts with `prefix`)."""
        r = self._call(self._env.ListScenarios, pb.environment_pb2.ListScenariosRequest(prefix=prefix))
        return [Scenario(s.name, s.description, EnvSpec.from_proto(s.spec),
                         [{"name": o.name, "default_value": o.default_value,
                           "description": o.description} for o in s.options])
                for s in r.scenarios]

    def scenario(self, name: str) -> Scenario:
        """One scenario by exact name; CadpError(NOT_FOUND) if unknown."""
        for s in self.scenarios(name):
            if s.name == name:
                return s
        raise CadpError(grpc.StatusCode.NOT_FOUND, "unknown scenario '%s'" % name)

    def create_environments(self, scenario: str, count: int = 1, seed: int = 0,
                            options: Optional[Dict[str, object]] = None,
                            record_frames: bool = False) -> Environments:
        """Creates `count` environments (env i gets seed + i); reset them before stepping."""
        opts = {k: (str(v).lower() if isinstance(v, bool) else str(v))
                for k, v in (options or {}).items()}
        r = self._call(self._env.CreateEnvironments, pb.environment_pb2.CreateEnvironmentsRequest(
            scenario=scenario, count=count, seed=seed, options=opts, record_frames=record_frames))
        return Environments(self, r.env_ids, EnvSpec.from_proto(r.spec), scenario)

    def list_environments(self) -> List[dict]:
        r = self._call(self._env.ListEnvironments, pb.environment_pb2.ListEnvironmentsRequest())
        return [{"env_id": e.env_id, "scenario": e.scenario, "seed": e.seed,
                 "options": dict(e.options), "episode_step": e.episode_step,
                 "needs_reset": e.needs_reset} for e in r.environments]

    # ---- training runs ----

    def presets(self) -> List[dict]:
        """The presets: name, description and config (a dict with the RunConfig field names)."""
        r = self._call(self._training.ListPresets, pb.training_pb2.ListPresetsRequest())
        return [{"name": p.name, "description": p.description,
                 "config": json_format.MessageToDict(p.config, preserving_proto_field_name=True)}
                for p in r.presets]

    def create_run(self, preset: str = "qmix_cadp", scenario: Optional[str] = None,
                   overrides: Optional[Dict[str, object]] = None, config: Optional[dict] = None,
                   start: bool = False) -> Run:
        """Creates a run from a preset, a partial config (a dict with RunConfig's field names,
        e.g. {"agent": {"hidden_dim": 32}}) and field-path overrides ({"pruning.alpha": 0.5}).

        >>> run = client.create_run(preset="qmix_cadp", scenario="combat/3m",
        ...                         overrides={"t_max": 20000}, start=True)
        """
        message = pb.training_pb2.RunConfig()
        if config:
            json_format.ParseDict(config, message)
        if scenario is not None:
            message.scenario = scenario
        opts = {k: (str(v).lower() if isinstance(v, bool) else str(v))
                for k, v in (overrides or {}).items()}
        r = self._call(self._training.CreateRun, pb.training_pb2.CreateRunRequest(
            preset=preset, config=message, overrides=opts, start=start), timeout=max(self.timeout, 60))
        return Run(self, r.run.run_id)

    def run(self, run_id: str) -> Run:
        """The run `run_id` (CadpError NOT_FOUND if unknown)."""
        self._call(self._training.GetRun, pb.training_pb2.GetRunRequest(run_id=run_id))
        return Run(self, run_id)

    def runs(self) -> List[dict]:
        """Every run on the server (oldest first) as dicts (see cadp_client.runs.run_to_dict)."""
        r = self._call(self._training.ListRuns, pb.training_pb2.ListRunsRequest())
        return [run_to_dict(x) for x in r.runs]

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
