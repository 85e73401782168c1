"""The values cadp_client returns and its error type, shared by client.py and runs.py.

Everything here is built from a proto message into numpy arrays and plain Python; nothing here
holds a channel or makes a call, so the modules that do (client.py, runs.py) import from it and it
imports neither (tests/python/test_client_layering.py checks that the package has no import cycle).

>>> from cadp_client.types import Batch, CadpError
>>> batch = envs.step(actions)          # a Batch: obs, state, avail_actions, reward, ...
"""
import dataclasses
from typing import Dict, List

import grpc
import numpy as np

from cadp_client.tensors import to_numpy

DEFAULT_ADDRESS = "127.0.0.1:50051"


class CadpError(Exception):
    """A failed call: `code` is the grpc.StatusCode, `details` the server's message.

    >>> try:
    ...     client.create_environments("matrix/nope")
    ... except CadpError as e:
    ...     assert e.code == grpc.StatusCode.NOT_FOUND
    """

    def __init__(self, code: grpc.StatusCode, details: str):
        super().__init__("%s: %s" % (code.name, details))
        self.code = code
        self.details = details

    @classmethod
    def from_rpc_error(cls, e: grpc.RpcError) -> "CadpError":
        """The CadpError of a failed unary call or stream.

        >>> except grpc.RpcError as e:
        ...     raise CadpError.from_rpc_error(e) from None
        """
        return cls(e.code(), e.details() or "")


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """A scenario's sizes and names (the proto EnvironmentSpec)."""
    n_agents: int
    n_actions: int
    obs_size: int
    state_size: int
    episode_limit: int
    unit_dim: int
    obs_feature_names: List[str]
    state_feature_names: List[str]
    action_names: List[str]
    # The keys of each step's info values, and the one that means a win ("" for none).
    step_info_keys: List[str] = dataclasses.field(default_factory=list)
    win_key: str = ""

    @classmethod
    def from_proto(cls, p) -> "EnvSpec":
        return cls(p.n_agents, p.n_actions, p.obs_size, p.state_size, p.episode_limit, p.unit_dim,
                   list(p.obs_feature_names), list(p.state_feature_names), list(p.action_names),
                   list(p.step_info_keys), p.win_key)

    def env_info(self) -> Dict[str, int]:
        """SMAC's get_env_info() dictionary."""
        return {"n_agents": self.n_agents, "n_actions": self.n_actions,
                "obs_shape": self.obs_size, "state_shape": self.state_size,
                "episode_limit": self.episode_limit, "unit_dim": self.unit_dim}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    spec: EnvSpec
    options: List[Dict[str, str]]


# SMAC's info values with their SMAC types (the wire carries every value as a double).
_INFO_TYPES = {"battle_won": bool, "dead_allies": int, "dead_enemies": int}


def _info_values(values) -> dict:
    return {k: _INFO_TYPES.get(k, float)(v) for k, v in sorted(values.items())}


@dataclasses.dataclass
class Batch:
    """B environments after a reset or a step, under SMAC's names.

    obs [B, N, obs_size] float32, state [B, state_size] float32, avail_actions [B, N, n_actions]
    uint8, reward [B] float32, terminated [B] bool, truncated [B] bool, info: B dicts, SMAC's
    info dict: the scenario's own keys (EnvSpec's step_info_keys; battle_won, dead_allies,
    dead_enemies for combat, as bool, int, int), episode_limit and episode_step.
    """
    env_ids: List[str]
    obs: np.ndarray
    state: np.ndarray
    avail_actions: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: List[dict]

    def won(self, spec: "EnvSpec", i: int = 0) -> bool:
        """Whether environment i's step won its episode (the spec's win_key, SMAC's battle_won;
        False for scenarios without one)."""
        return bool(spec.win_key) and bool(self.info[i].get(spec.win_key, False))

    @classmethod
    def from_proto(cls, b) -> "Batch":
        info = [dict(_info_values(i.values), episode_limit=i.episode_limit,
                     episode_step=i.episode_step) for i in b.infos]
        return cls(list(b.env_ids), to_numpy(b.observations), to_numpy(b.state),
                   to_numpy(b.avail_actions), np.asarray(b.rewards, np.float32),
                   np.asarray(b.terminated, bool), np.asarray(b.truncated, bool), info)

    @property
    def done(self) -> np.ndarray:
        """Episode over (terminated or truncated), per environment."""
        return self.terminated | self.truncated


class ActResult:
    """What Act returned: actions [B, N], q_values [B, N, A] or None, action_probs [B, N, A] or
    None, attention [B, H, N, N] or None, batch (a cadp_client.Batch when the environments were
    stepped) or None."""

    def __init__(self, response, n_agents: int):
        self.actions = np.asarray(response.actions, np.int32).reshape(-1, n_agents)
        self.q_values = to_numpy(response.q_values) if response.HasField("q_values") else None
        self.action_probs = (to_numpy(response.action_probs)
                             if response.HasField("action_probs") else None)
        self.attention = to_numpy(response.attention) if response.HasField("attention") else None
        self.batch = Batch.from_proto(response.batch) if response.HasField("batch") else None


def frame_to_dict(f) -> dict:
    """A recorded Frame message (GetFrames, Evaluate with record) as a plain dict: the map's size
    and each unit's team, type, position, health, shield, alive and target."""
    return {"episode_step": f.episode_step, "map_width": f.map_width, "map_height": f.map_height,
            "units": [{"team": u.team, "unit_type": u.unit_type, "x": u.x, "y": u.y,
                       "health": u.health, "health_max": u.health_max, "shield": u.shield,
                       "shield_max": u.shield_max, "alive": u.alive, "target": u.target}
                      for u in f.units]}
