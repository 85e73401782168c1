"""Client-hosted environments: serve your own multi-agent environment to a cadp-server.

`host(client, "remote/5m_vs_6m", env_fn, slots=k)` opens EnvironmentService.HostEnvironments,
registers the scenario with the spec of `env_fn()`'s environment and serves k environments (one
`env_fn()` each) for as long as the returned Host lives: the server then trains, acts and
evaluates on `remote/5m_vs_6m` as on a native scenario (docs/hosted.md).

An environment is any object with SMAC's StarCraft2Env interface: get_env_info(), reset(),
step(actions) -> (reward, terminated, info), get_obs(), get_state(), get_avail_actions(),
close(). So `smac.env.StarCraft2Env(map_name="5m_vs_6m")` works unchanged;
`PettingZooParallel` adapts a PettingZoo parallel environment. Neither smac nor pettingzoo is a
dependency (and neither was available where this was written: both are exercised here through
test doubles with their exact signatures).

>>> from smac.env import StarCraft2Env
>>> with Client("127.0.0.1:50051", token=admin_token) as client:
...     with host(client, "remote/5m_vs_6m", lambda: StarCraft2Env(map_name="5m_vs_6m"),
...               slots=9) as h:
...         run = client.create_run("qmix_cadp", "remote/5m_vs_6m", start=True)
...         run.wait()
"""
import logging
import queue
import threading
import traceback
from typing import Callable, List, Optional, Sequence

import grpc
import numpy as np

from cadp_client._proto import environment_pb2 as env_pb
from cadp_client._proto import environment_pb2_grpc
from cadp_client.tensors import from_numpy
from cadp_client.types import CadpError, EnvSpec

_log = logging.getLogger("cadp_client.hosting")

# SMAC's info keys (starcraft2.py step), the default step info of a hosted scenario.
SMAC_INFO_KEYS = ("battle_won", "dead_allies", "dead_enemies")


def spec_of(env, info_keys: Sequence[str] = SMAC_INFO_KEYS, win_key: Optional[str] = "battle_won",
            unit_dim: Optional[int] = None) -> EnvSpec:
    """The EnvSpec of a StarCraft2Env-like object: get_env_info() (n_agents, n_actions,
    obs_shape, state_shape, episode_limit, and unit_dim where the env_info or the object has
    it), feature names from get_obs_feature_names()/get_state_feature_names() when it has them."""
    info = env.get_env_info()
    if unit_dim is None:
        unit_dim = int(info.get("unit_dim", getattr(env, "unit_dim", 0)) or 0)

    def names(method):
        f = getattr(env, method, None)
        return [str(n) for n in f()] if callable(f) else []

    def size(v):
        return int(np.prod(v)) if isinstance(v, (tuple, list)) else int(v)

    return EnvSpec(n_agents=int(info["n_agents"]), n_actions=int(info["n_actions"]),
                   obs_size=size(info["obs_shape"]), state_size=size(info["state_shape"]),
                   episode_limit=int(info["episode_limit"]), unit_dim=unit_dim,
                   obs_feature_names=names("get_obs_feature_names"),
                   state_feature_names=names("get_state_feature_names"), action_names=[],
                   step_info_keys=list(info_keys), win_key=win_key or "")


def _spec_proto(spec: EnvSpec) -> "env_pb.EnvironmentSpec":
    return env_pb.EnvironmentSpec(
        n_agents=spec.n_agents, n_actions=spec.n_actions, obs_size=spec.obs_size,
        state_size=spec.state_size, episode_limit=spec.episode_limit, unit_dim=spec.unit_dim,
        obs_feature_names=spec.obs_feature_names, state_feature_names=spec.state_feature_names,
        action_names=spec.action_names, step_info_keys=spec.step_info_keys, win_key=spec.win_key)


def _shaped(values, dtype, shape):
    """`values` as a Tensor of `shape` when it has that many elements; otherwise as it is (flat),
    so that the server names the slot and the sizes in its fault rather than the host failing."""
    array = np.asarray(values, dtype)
    if array.size == int(np.prod(shape)):
        array = array.reshape(shape)
    return from_numpy(array.reshape(-1) if array.shape != tuple(shape) else array, dtype=dtype)


class _Slot:
    """One environment and the thread that runs its commands in order."""

    def __init__(self, host: "Host", index: int, env):
        self.host, self.index, self.env = host, index, env
        self.commands: "queue.Queue" = queue.Queue()
        self.thread = threading.Thread(target=self._loop, name="cadp-host-slot-%d" % index,
                                       daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while True:
            command = self.commands.get()
            if command is None:
                return
            try:
                reply = self.host._run(self.env, command)
            except Exception as e:  # the environment raised: the host cannot go on honestly
                self.host._fail("slot %d: the environment raised during %s: %s" % (
                    self.index, env_pb.HostCommandKind.Name(command.kind), "".join(
                        traceback.format_exception_only(type(e), e)).strip()))
                return
            self.host._send(env_pb.HostEnvironmentsRequest(reply=reply))


class Host:
    """A running host (what host() returns): serves its environments on a background thread
    until close(), the end of a `with` block, or the end of the stream (the server draining, a
    network failure, or an environment that raised). wait() blocks until then and raises
    CadpError if the stream ended with an error."""

    def __init__(self, client, name: str, env_fn: Callable[[], object], slots: int = 1,
                 seeded_resets: bool = False, command_timeout: float = 30.0,
                 description: str = "", info_keys: Sequence[str] = SMAC_INFO_KEYS,
                 win_key: Optional[str] = "battle_won", unit_dim: Optional[int] = None,
                 registration_timeout: float = 30.0):
        if slots < 1:
            raise ValueError("slots must be at least 1")
        self.name = name
        self.seeded_resets = seeded_resets
        self._envs = [env_fn() for _ in range(slots)]
        self.spec = spec_of(self._envs[0], info_keys, win_key, unit_dim)
        self._outgoing: "queue.Queue" = queue.Queue()
        self._error: Optional[CadpError] = None
        self._registered = threading.Event()
        self._done = threading.Event()
        self._lock = threading.Lock()
        self.commands = 0  # commands served, for the curious and the bench
        stub = environment_pb2_grpc.EnvironmentServiceStub(client._channel)
        self._outgoing.put(env_pb.HostEnvironmentsRequest(registration=env_pb.HostRegistration(
            scenario=name, description=description, spec=_spec_proto(self.spec), slots=slots,
            seeded_resets=seeded_resets, command_timeout_ms=int(command_timeout * 1000))))
        self._call = stub.HostEnvironments(self._requests())
        self._slots: List[_Slot] = []
        self._reader = threading.Thread(target=self._read, name="cadp-host-reader", daemon=True)
        self._reader.start()
        if not self._registered.wait(registration_timeout) or self._error is not None:
            self.close()
            raise self._error or CadpError(grpc.StatusCode.DEADLINE_EXCEEDED,
                                           "the server did not acknowledge the registration")

    # ---- the stream ----

    def _requests(self):
        while True:
            message = self._outgoing.get()
            if message is None:
                return
            yield message

    def _send(self, message) -> None:
        self._outgoing.put(message)

    def _read(self) -> None:
        try:
            for response in self._call:
                if response.HasField("registered"):
                    self.spec = EnvSpec.from_proto(response.registered.spec)
                    self._slots = [_Slot(self, i, env) for i, env in enumerate(self._envs)]
                    self._registered.set()
                elif response.HasField("command"):
                    c = response.command
                    if not 0 <= c.slot < len(self._slots):
                        self._fail("the server sent a command for slot %d" % c.slot)
                        break
                    self._slots[c.slot].commands.put(c)
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.CANCELLED or self._error is not None:
                with self._lock:
                    self._error = self._error or CadpError.from_rpc_error(e)
        finally:
            self._registered.set()
            self._finish()

    def _fail(self, message: str) -> None:
        _log.error("host of %s: %s", self.name, message)
        with self._lock:
            self._error = self._error or CadpError(grpc.StatusCode.ABORTED, message)
        self._call.cancel()

    def _finish(self) -> None:
        self._outgoing.put(None)
        for s in self._slots:
            s.commands.put(None)
        self._done.set()

    # ---- one command ----

    def _run(self, env, c) -> "env_pb.HostReply":
        spec = self.spec
        reply = env_pb.HostReply(command_id=c.command_id, slot=c.slot)
        if c.kind == env_pb.HOST_COMMAND_KIND_RESET:
            if self.seeded_resets and c.HasField("seed"):
                env.reset(seed=c.seed)
            else:
                env.reset()
        elif c.kind == env_pb.HOST_COMMAND_KIND_STEP:
            reward, terminated, info = env.step([int(a) for a in c.actions])
            info = info or {}
            reply.reward = float(reward)
            reply.terminated = bool(terminated)
            reply.episode_limit = bool(info.get("episode_limit", False))
            reply.info_values.extend(float(info.get(k, 0.0)) for k in spec.step_info_keys)
        else:
            raise ValueError("unknown command kind %d" % c.kind)
        n = spec.n_agents
        reply.observations.CopyFrom(_shaped(env.get_obs(), np.float32, (n, spec.obs_size)))
        reply.state.CopyFrom(_shaped(env.get_state(), np.float32, (spec.state_size,)))
        reply.avail_actions.CopyFrom(_shaped(env.get_avail_actions(), np.uint8,
                                             (n, spec.n_actions)))
        self.commands += 1
        return reply

    # ---- lifetime ----

    def wait(self, timeout: Optional[float] = None) -> bool:
        """Blocks until the stream ends (True) or `timeout` seconds pass (False); raises the
        stream's error, if it ended with one."""
        if not self._done.wait(timeout):
            return False
        if self._error is not None:
            raise self._error
        return True

    @property
    def error(self) -> Optional[CadpError]:
        return self._error

    def close(self, timeout: float = 10.0) -> None:
        """Ends the stream (the server's runs on this scenario pause until a host returns) and
        closes the environments. The stream is half-closed and its end awaited (the server has
        then let go of the name: a new host may register it at once); after `timeout` seconds
        it is cancelled."""
        self._outgoing.put(None)
        if not self._done.wait(timeout):
            self._call.cancel()
            self._done.wait(timeout)
        for env in self._envs:
            try:
                env.close()
            except Exception:  # closing is best effort
                _log.exception("closing an environment of %s", self.name)
        self._envs = []

    def __enter__(self) -> "Host":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def host(client, name: str, env_fn: Callable[[], object], slots: int = 1, **kwargs) -> Host:
    """Registers `name` ("remote/<name>") on `client`'s server and serves `slots` environments
    made by `env_fn` (SMAC's StarCraft2Env interface) until the returned Host is closed.

    Keyword arguments: seeded_resets (False, as SMAC: the environment is seeded at construction;
    True: reset(seed=...) is called when the server sends a seed), command_timeout (seconds the
    server waits for each reply, 30), description, info_keys (the info dict keys reported each
    step, SMAC's), win_key ("battle_won"), unit_dim (default: from get_env_info or the env).
    Raises CadpError: INVALID_ARGUMENT (a bad name or spec, or another spec than the runs that
    wait for this name), ALREADY_EXISTS (hosted elsewhere), PERMISSION_DENIED (not an admin token).

    >>> with host(client, "remote/coin", CoinGame, slots=4):
    ...     client.create_run("qmix", "remote/coin", start=True).wait()
    """
    return Host(client, name, env_fn, slots, **kwargs)


class PettingZooParallel:
    """A PettingZoo parallel environment (pettingzoo.utils.env.ParallelEnv: reset(seed, options)
    -> (observations, infos); step(actions) -> (observations, rewards, terminations, truncations,
    infos); possible_agents, agents, observation_space(agent), action_space(agent), state(),
    close()) with SMAC's interface, for host().

    Agents are possible_agents in order; actions are Discrete. The team reward is the sum of the
    agents' rewards; the episode ends when no agent is left or all are terminated or truncated
    (episode_limit in the info when truncation ended it). An agent's mask is
    infos[agent]["action_mask"] or observations[agent]["action_mask"] where the environment
    gives one (its observation then is observations[agent]["observation"]), else all actions; an
    agent that is done keeps its slot with zeros and only action 0. The state is env.state() if
    the environment has state_space, else the agents' observations concatenated.

    >>> host(client, "remote/pistonball", lambda: PettingZooParallel(
    ...     pistonball_v6.parallel_env(), episode_limit=125), slots=2)
    """

    def __init__(self, env, episode_limit: int):
        self.env = env
        self.agents = list(env.possible_agents)
        self.episode_limit = int(episode_limit)
        space = env.observation_space(self.agents[0])
        inner = getattr(space, "spaces", None)
        if isinstance(inner, dict) and "observation" in inner:
            space = inner["observation"]
        self.obs_size = int(np.prod(space.shape))
        self.n_actions = int(env.action_space(self.agents[0]).n)
        self.has_state = hasattr(env, "state_space")
        self.state_size = (int(np.prod(env.state_space.shape)) if self.has_state
                           else self.obs_size * len(self.agents))
        self._obs = {}
        self._masks = {}
        self._done = set()

    def get_env_info(self) -> dict:
        return {"n_agents": len(self.agents), "n_actions": self.n_actions,
                "obs_shape": self.obs_size, "state_shape": self.state_size,
                "episode_limit": self.episode_limit, "unit_dim": 0}

    def _take(self, observations, infos) -> None:
        for a in self.agents:
            o = observations.get(a)
            mask = (infos.get(a) or {}).get("action_mask")
            if isinstance(o, dict):
                mask = o.get("action_mask", mask)
                o = o.get("observation")
            if o is not None:
                self._obs[a] = np.asarray(o, np.float32).reshape(-1)
            if mask is not None:
                self._masks[a] = np.asarray(mask, np.uint8).reshape(-1)

    def reset(self, seed: Optional[int] = None):
        self._obs, self._masks, self._done = {}, {}, set()
        observations, infos = self.env.reset(seed=seed)
        self._take(observations, infos)
        return self.get_obs(), self.get_state()

    def step(self, actions):
        live = {a: int(actions[i]) for i, a in enumerate(self.agents)
                if a not in self._done and a in self.env.agents}
        observations, rewards, terminations, truncations, infos = self.env.step(live)
        self._take(observations, infos)
        reward = float(sum(rewards.get(a, 0.0) for a in live))
        truncated = False
        for a in live:
            if terminations.get(a, False) or truncations.get(a, False):
                self._done.add(a)
                truncated = truncated or (truncations.get(a, False) and not terminations.get(a))
        done = not self.env.agents or all(a in self._done for a in self.agents)
        info = {"episode_limit": True} if done and truncated else {}
        return reward, done, info

    def get_obs(self) -> List[np.ndarray]:
        return [np.zeros(self.obs_size, np.float32) if a in self._done or a not in self._obs
                else self._obs[a] for a in self.agents]

    def get_state(self) -> np.ndarray:
        if self.has_state:
            return np.asarray(self.env.state(), np.float32).reshape(-1)
        return np.concatenate(self.get_obs())

    def get_avail_actions(self) -> List[List[int]]:
        out = []
        for a in self.agents:
            if a in self._done:
                row = [1] + [0] * (self.n_actions - 1)
            else:
                m = self._masks.get(a)
                # An all-zero mask goes to the server as it is: a fault it reports by slot.
                row = [1] * self.n_actions if m is None else [int(v) for v in m]
            out.append(row)
        return out

    def close(self) -> None:
        self.env.close()
