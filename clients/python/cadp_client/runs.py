"""Training runs and acting over gRPC: Run objects returned by Client.create_run / Client.run.

A Run calls through the Client that made it (its channel, deadlines and error mapping) without
importing client.py: client.py imports this module, not the other way round.
"""
import json
import time
from typing import Dict, Iterator, List, Optional

import grpc
import numpy as np
from google.protobuf import json_format

from cadp_client import _proto as pb
from cadp_client.tensors import from_numpy, to_numpy
from cadp_client.types import ActResult, CadpError, EnvSpec, frame_to_dict

_MODES = {
    "c": pb.policy_pb2.EXECUTION_MODE_CENTRALIZED,
    "centralized": pb.policy_pb2.EXECUTION_MODE_CENTRALIZED,
    "d": pb.policy_pb2.EXECUTION_MODE_DECENTRALIZED,
    "decentralized": pb.policy_pb2.EXECUTION_MODE_DECENTRALIZED,
}
_PHASES = {"advising": pb.training_pb2.PHASE_ADVISING, "pruning": pb.training_pb2.PHASE_PRUNING}
FINAL_STATES = ("COMPLETED", "STOPPED", "FAILED")


def mode_value(mode: str) -> int:
    """"c"/"centralized" or "d"/"decentralized" -> the proto ExecutionMode."""
    try:
        return _MODES[mode.lower()]
    except KeyError:
        raise ValueError("mode must be 'c' (centralized) or 'd' (decentralized), got %r" % mode)


def selection_value(selection: str) -> int:
    """"" (the policy's default), "epsilon_greedy", "greedy" or "sample" -> ActionSelection."""
    name = "ACTION_SELECTION_" + (selection.upper() if selection else "UNSPECIFIED")
    try:
        return pb.policy_pb2.ActionSelection.Value(name)
    except ValueError:
        raise ValueError("selection must be '', 'epsilon_greedy', 'greedy' or 'sample', got %r"
                         % selection)


def _short(enum_name: str, prefix: str) -> str:
    return enum_name[len(prefix):] if enum_name.startswith(prefix) else enum_name


def run_to_dict(r) -> dict:
    """A Run message as a plain dict (state and phase without their enum prefixes)."""
    return {
        "run_id": r.run_id, "preset": r.preset,
        "state": _short(pb.training_pb2.RunState.Name(r.state), "RUN_STATE_"),
        "phase": _short(pb.training_pb2.Phase.Name(r.phase), "PHASE_").lower(),
        "phase_manual": r.phase_manual, "t_env": r.t_env, "episode": r.episode,
        "created_at": r.created_at, "error": r.error,
        "latest_checkpoint_t_env": r.latest_checkpoint_t_env,
        "scenario": r.config.scenario, "t_max": r.config.t_max,
        "latest_metrics": metric_to_dict(r.latest_metrics) if r.HasField("latest_metrics") else None,
    }


def metric_to_dict(p) -> dict:
    """A MetricPoint as one metrics.jsonl record."""
    out = {"t_env": p.t_env, "episode": p.episode,
           "phase": _short(pb.training_pb2.Phase.Name(p.phase), "PHASE_").lower()}
    out.update(dict(p.values))
    return out


def event_to_dict(e) -> dict:
    """A RunEvent as {"kind": ..., "sequence", "t_env", ...fields of the event}."""
    kind = e.WhichOneof("event")
    out = {"kind": kind, "sequence": e.sequence, "t_env": e.t_env}
    if kind == "progress":
        out["metrics"] = metric_to_dict(e.progress.metrics)
    elif kind == "evaluation":
        out.update(mode=_short(pb.policy_pb2.ExecutionMode.Name(e.evaluation.mode),
                               "EXECUTION_MODE_").lower(),
                   episodes=e.evaluation.episodes, battle_won_mean=e.evaluation.battle_won_mean,
                   return_mean=e.evaluation.return_mean)
    elif kind == "phase_change":
        out.update(phase=_short(pb.training_pb2.Phase.Name(e.phase_change.phase), "PHASE_").lower(),
                   manual=e.phase_change.manual)
    elif kind == "checkpoint":
        out.update(checkpoint_t_env=e.checkpoint.t_env, path=e.checkpoint.path)
    elif kind == "finished":
        out["state"] = _short(pb.training_pb2.RunState.Name(e.finished.state), "RUN_STATE_")
    elif kind == "failed":
        out["error"] = e.failed.error
    return out


class Run:
    """A training run on the server.

    >>> run = client.create_run(preset="qmix_cadp", scenario="combat/3m", start=True)
    >>> for event in run.watch():
    ...     print(event["kind"], event["t_env"])
    >>> run.evaluate(mode="both", episodes=16)
    """

    def __init__(self, client, run_id: str):
        self._client = client
        self.run_id = run_id

    def __repr__(self) -> str:
        return "Run(%r)" % self.run_id

    def _call(self, method, request, timeout=None):
        return self._client._call(method, request, timeout)

    @property
    def _training(self):
        return self._client._training

    def info(self) -> dict:
        """State, phase, t_env, ... (see run_to_dict)."""
        r = self._call(self._training.GetRun, pb.training_pb2.GetRunRequest(run_id=self.run_id))
        return run_to_dict(r.run)

    @property
    def state(self) -> str:
        return self.info()["state"]

    def config(self) -> dict:
        r = self._call(self._training.GetRun, pb.training_pb2.GetRunRequest(run_id=self.run_id))
        return json_format.MessageToDict(r.run.config, preserving_proto_field_name=True)

    def spec(self) -> EnvSpec:
        r = self._call(self._training.GetRun, pb.training_pb2.GetRunRequest(run_id=self.run_id))
        return EnvSpec.from_proto(r.run.spec)

    def start(self) -> dict:
        return run_to_dict(self._call(self._training.StartRun, pb.training_pb2.StartRunRequest(
            run_id=self.run_id)).run)

    def pause(self) -> dict:
        """Pauses at the next iteration boundary, with a checkpoint."""
        return run_to_dict(self._call(self._training.PauseRun, pb.training_pb2.PauseRunRequest(
            run_id=self.run_id), timeout=max(self._client.timeout, 130)).run)

    def resume(self) -> dict:
        return run_to_dict(self._call(self._training.ResumeRun, pb.training_pb2.ResumeRunRequest(
            run_id=self.run_id)).run)

    def stop(self) -> dict:
        return run_to_dict(self._call(self._training.StopRun, pb.training_pb2.StopRunRequest(
            run_id=self.run_id), timeout=max(self._client.timeout, 130)).run)

    def delete(self) -> None:
        self._call(self._training.DeleteRun, pb.training_pb2.DeleteRunRequest(run_id=self.run_id),
                   timeout=max(self._client.timeout, 130))

    def set_phase(self, phase: str) -> dict:
        """"advising" or "pruning", from now on (the schedule no longer changes it)."""
        if phase not in _PHASES:
            raise ValueError("phase must be 'advising' or 'pruning'")
        return run_to_dict(self._call(self._training.SetPhase, pb.training_pb2.SetPhaseRequest(
            run_id=self.run_id, phase=_PHASES[phase])).run)

    def watch(self, from_start: bool = True, timeout: Optional[float] = None) -> Iterator[dict]:
        """Iterates over the run's events (dicts, see event_to_dict) until it finishes."""
        stream = self._training.WatchRun(
            pb.training_pb2.WatchRunRequest(run_id=self.run_id, from_start=from_start),
            timeout=timeout)
        try:
            for event in stream:
                yield event_to_dict(event)
        except grpc.RpcError as e:
            if e.code() == grpc.StatusCode.CANCELLED:
                return
            raise CadpError.from_rpc_error(e) from None
        finally:
            stream.cancel()

    def wait(self, timeout: float = 600.0, poll: float = 0.5) -> dict:
        """Blocks until the run reaches a final state (or is paused); returns info()."""
        deadline = time.time() + timeout
        while True:
            info = self.info()
            if info["state"] in FINAL_STATES or info["state"] == "PAUSED":
                return info
            if time.time() > deadline:
                raise TimeoutError("run %s still %s after %.0f s" % (self.run_id, info["state"],
                                                                     timeout))
            time.sleep(poll)

    def evaluate(self, mode: str = "both", episodes: int = 0, record: bool = False,
                 timeout: float = 600.0) -> Dict[str, dict]:
        """Greedy test episodes: {"c": {...}, "d": {...}} (one key per evaluated mode), each with
        episodes, battle_won_mean, return_mean, episode_length_mean and, with record, a list of
        recorded episodes (frames as dicts, attention [T, H, N, N], actions)."""
        modes = [] if mode == "both" else [mode_value(mode)]
        r = self._call(self._training.Evaluate, pb.training_pb2.EvaluateRequest(
            run_id=self.run_id, modes=modes, episodes=episodes, record=record), timeout=timeout)
        out = {}
        for res in r.results:
            key = "c" if res.mode == pb.policy_pb2.EXECUTION_MODE_CENTRALIZED else "d"
            out[key] = {"episodes": res.episodes, "battle_won_mean": res.battle_won_mean,
                        "return_mean": res.return_mean,
                        "episode_length_mean": res.episode_length_mean}
            if record:
                out[key]["recorded"] = [
                    {"frames": [frame_to_dict(f) for f in e.frames],
                     "attention": to_numpy(e.attention) if e.HasField("attention") else None,
                     "actions": list(e.actions)} for e in res.recorded]
        return out

    def metrics(self, since_t_env: int = 0, limit: int = 0) -> List[dict]:
        """The metrics.jsonl records (dicts with the schema's names)."""
        r = self._call(self._training.GetMetrics, pb.training_pb2.GetMetricsRequest(
            run_id=self.run_id, since_t_env=since_t_env, limit=limit))
        return [metric_to_dict(p) for p in r.points]

    def save_checkpoint(self) -> int:
        r = self._call(self._training.SaveCheckpoint, pb.training_pb2.SaveCheckpointRequest(
            run_id=self.run_id), timeout=max(self._client.timeout, 130))
        return r.checkpoint.t_env

    def restore(self, t_env: int = 0) -> dict:
        return run_to_dict(self._call(self._training.RestoreRun, pb.training_pb2.RestoreRunRequest(
            run_id=self.run_id, t_env=t_env), timeout=max(self._client.timeout, 130)).run)

    # ---- acting ----

    def act(self, envs, mode: str = "d", epsilon: float = 0.0, step: bool = False,
            q_values: bool = False, attention: bool = False, selection: str = "",
            action_probs: bool = False) -> ActResult:
        """Actions for server-owned environments (an Environments object or a list of env ids),
        from their current observations; with step=True the environments step with them.
        selection: "epsilon_greedy", "greedy" or "sample" ("": the policy's default);
        action_probs=True returns the distribution the actions were drawn from."""
        env_ids = list(getattr(envs, "env_ids", envs))
        r = self._call(self._client._policy.Act, pb.policy_pb2.ActRequest(
            run_id=self.run_id, mode=mode_value(mode), env_ids=env_ids, epsilon=epsilon,
            step_environments=step, return_q_values=q_values, return_attention=attention,
            action_selection=selection_value(selection), return_action_probs=action_probs))
        return ActResult(r, len(r.actions) // max(1, len(env_ids)))

    def act_session(self, session_id: str, obs, avail_actions=None, reset: bool = False,
                    mode: str = "d", epsilon: float = 0.0, q_values: bool = False,
                    attention: bool = False, selection: str = "",
                    action_probs: bool = False) -> ActResult:
        """Actions for client-supplied observations obs [B, N, obs_size] (and 0/1 masks
        [B, N, n_actions]); the session keeps the recurrent state; reset=True starts episodes."""
        obs = np.asarray(obs, np.float32)
        request = pb.policy_pb2.ActRequest(
            run_id=self.run_id, mode=mode_value(mode), session_id=session_id,
            observations=from_numpy(obs), reset=reset, epsilon=epsilon,
            return_q_values=q_values, return_attention=attention,
            action_selection=selection_value(selection), return_action_probs=action_probs)
        if avail_actions is not None:
            request.avail_actions.CopyFrom(from_numpy(avail_actions, np.uint8))
        r = self._call(self._client._policy.Act, request)
        return ActResult(r, obs.shape[1])

    def close_session(self, session_id: str) -> None:
        self._call(self._client._policy.CloseSession, pb.policy_pb2.CloseSessionRequest(
            run_id=self.run_id, session_id=session_id))

    def attention(self, envs=None, mode: str = "c", session_id: str = "", obs=None) -> np.ndarray:
        """Confidence matrices [B, H, N, N] for environments (or a session's observations),
        without advancing the recurrent state; the identity in decentralized mode."""
        request = pb.policy_pb2.GetAttentionRequest(run_id=self.run_id, mode=mode_value(mode),
                                                    session_id=session_id)
        if envs is not None:
            request.env_ids.extend(list(getattr(envs, "env_ids", envs)))
        if obs is not None:
            request.observations.CopyFrom(from_numpy(obs))
        r = self._call(self._client._policy.GetAttention, request)
        return to_numpy(r.attention)

    def export(self, path: str) -> str:
        """Writes the decentralized policy as an .npz (docs/export.md); returns the path."""
        r = self._call(self._client._policy.ExportPolicy,
                       pb.policy_pb2.ExportPolicyRequest(run_id=self.run_id))
        arrays = {t.name: to_numpy(t.tensor).astype(np.float32) for t in r.tensors}
        l = r.input_layout
        layout = {"n_agents": l.n_agents, "n_actions": l.n_actions, "obs_size": l.obs_size,
                  "input_last_action": l.input_last_action, "input_agent_id": l.input_agent_id,
                  "input_size": l.input_size, "agent_kind": l.agent_kind,
                  "advice_path": l.advice_path, "hidden_dim": l.hidden_dim,
                  "attention_heads": l.attention_heads,
                  "attention_embed_dim": l.attention_embed_dim,
                  "architecture": l.architecture or "pymarl", "recurrent": l.recurrent,
                  "t_env": r.t_env}
        arrays["__layout__"] = np.frombuffer(json.dumps(layout).encode(), np.uint8)
        with open(path, "wb") as f:
            np.savez(f, **arrays)
        return path
