"""The hosting adapters against test doubles with the real packages' signatures (neither smac nor
pettingzoo can be installed here; docs/hosted.md says so): SMAC's StarCraft2Env
(smac/env/starcraft2/starcraft2.py: get_env_info, reset() -> (obs, state), step(actions) ->
(reward, terminated, info), get_obs, get_state, get_avail_actions, close, unit_dim) and
PettingZoo's ParallelEnv (pettingzoo/utils/env.py: reset(seed=None, options=None) ->
(observations, infos), step(actions) -> (observations, rewards, terminations, truncations,
infos), possible_agents, agents, observation_space(agent), action_space(agent), state(),
state_space, close)."""
from typing import Dict, Optional

import numpy as np

from cadp_client import PettingZooParallel, host
from cadp_client.hosting import spec_of


class Box:
    """gymnasium.spaces.Box's `shape`."""

    def __init__(self, shape):
        self.shape = tuple(shape)


class Discrete:
    """gymnasium.spaces.Discrete's `n`."""

    def __init__(self, n):
        self.n = n


class FakeStarCraft2Env:
    """StarCraft2Env's public methods with their signatures (smac 1.0): map_name and seed at
    construction, reset() returning (obs, state), info with battle_won always and dead_allies,
    dead_enemies at the end, episode_limit only for a timeout with continuing_episode."""

    def __init__(self, map_name="8m", seed=None, continuing_episode=False, **kwargs):
        self.map_name = map_name
        self.n_agents, self.n_actions, self.episode_limit = 3, 9, 4
        self.unit_dim = 5
        self.continuing_episode = continuing_episode
        self._rng = np.random.default_rng(seed)
        self._t = 0
        self.closed = False

    def get_env_info(self):
        return {"state_shape": 20, "obs_shape": 7, "n_actions": self.n_actions,
                "n_agents": self.n_agents, "episode_limit": self.episode_limit}

    def reset(self):
        self._t = 0
        return self.get_obs(), self.get_state()

    def step(self, actions):
        assert len(actions) == self.n_agents
        self._t += 1
        info = {"battle_won": False}
        terminated = self._t >= self.episode_limit
        if terminated:
            info["dead_allies"], info["dead_enemies"] = 1, 3
            info["battle_won"] = True
        return 0.25 * self._t, terminated, info

    def get_obs(self):
        return [self.get_obs_agent(i) for i in range(self.n_agents)]

    def get_obs_agent(self, agent_id):
        return np.full(7, agent_id + self._t, np.float32)

    def get_state(self):
        return np.arange(20, dtype=np.float32) + self._t

    def get_avail_actions(self):
        return [self.get_avail_agent_actions(i) for i in range(self.n_agents)]

    def get_avail_agent_actions(self, agent_id):
        return [0, 1] + [1] * (self.n_actions - 2) if self._t < 2 else [1] + [0] * 8

    def close(self):
        self.closed = True

    def seed(self):
        return 0


def test_smac_env_is_hosted_unchanged(client):
    spec = spec_of(FakeStarCraft2Env())
    assert (spec.n_agents, spec.n_actions, spec.obs_size, spec.state_size, spec.episode_limit,
            spec.unit_dim) == (3, 9, 7, 20, 4, 5)
    with host(client, "remote/fake8m", lambda: FakeStarCraft2Env(map_name="8m"), slots=1):
        s = client.scenario("remote/fake8m")
        assert s.spec.unit_dim == 5 and s.spec.win_key == "battle_won"
        with client.create_environments("remote/fake8m") as envs:
            b = envs.reset()
            assert b.obs[0, 2].tolist() == [2.0] * 7
            assert b.avail_actions[0, 0].tolist() == [0, 1] + [1] * 7
            for t in range(1, 5):
                b = envs.step([[1, 1, 1]] if t < 3 else [[0, 0, 0]])
            assert b.terminated[0] and b.reward[0] == 1.0
            assert b.info[0]["battle_won"] and b.info[0]["dead_enemies"] == 3


class FakeParallelEnv:
    """A PettingZoo ParallelEnv double: two agents, Box observations, Discrete(3) actions, an
    action mask in infos, a state; agent_1 is terminated after the first step, the episode is
    truncated at max_cycles."""

    metadata = {"name": "fake_parallel_v0"}

    def __init__(self, max_cycles: int = 3):
        self.possible_agents = ["agent_0", "agent_1"]
        self.agents = []
        self.max_cycles = max_cycles
        self.state_space = Box((4,))
        self._t = 0
        self.seen_seeds = []

    def observation_space(self, agent):
        return Box((2,))

    def action_space(self, agent):
        return Discrete(3)

    def _obs(self):
        return {a: np.array([i, self._t], np.float32) for i, a in enumerate(self.agents)}

    def _infos(self):
        return {a: {"action_mask": np.array([1, 1, 0], np.int8)} for a in self.agents}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        self.seen_seeds.append(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._obs(), self._infos()

    def step(self, actions: Dict[str, int]):
        assert set(actions) == set(self.agents), actions
        self._t += 1
        rewards = {a: float(actions[a]) for a in self.agents}
        terminations = {a: a == "agent_1" for a in self.agents}
        truncations = {a: self._t >= self.max_cycles for a in self.agents}
        obs, infos = self._obs(), self._infos()
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos

    def state(self):
        return np.full(4, self._t, np.float32)

    def close(self):
        pass


def test_pettingzoo_parallel_adapter():
    env = PettingZooParallel(FakeParallelEnv(max_cycles=3), episode_limit=3)
    assert env.get_env_info() == {"n_agents": 2, "n_actions": 3, "obs_shape": 2,
                                  "state_shape": 4, "episode_limit": 3, "unit_dim": 0}
    env.reset(seed=7)
    assert env.env.seen_seeds == [7]
    assert env.get_avail_actions() == [[1, 1, 0], [1, 1, 0]]
    reward, done, info = env.step([1, 1])
    assert (reward, done, info) == (2.0, False, {})
    # agent_1 terminated: zeros and only the no-op from now on; its action is not sent.
    assert env.get_obs()[1].tolist() == [0.0, 0.0]
    assert env.get_avail_actions() == [[1, 1, 0], [1, 0, 0]]
    assert env.get_state().tolist() == [1.0] * 4
    reward, done, info = env.step([0, 0])
    assert (reward, done) == (0.0, False)
    reward, done, info = env.step([1, 0])
    assert (reward, done, info) == (1.0, True, {"episode_limit": True})


def test_pettingzoo_environment_is_hosted_and_trained_on(client):
    with host(client, "remote/fakepz", lambda: PettingZooParallel(FakeParallelEnv(), 3),
              slots=2, info_keys=(), win_key=None, seeded_resets=True):
        s = client.scenario("remote/fakepz")
        assert s.spec.step_info_keys == [] and s.spec.win_key == ""
        run = client.create_run("vdn", "remote/fakepz", overrides={
            "t_max": 200, "learner.batch_size": 4, "learner.buffer_size": 32,
            "agent.hidden_dim": 8, "evaluation.test_interval": 100,
            "evaluation.test_episodes": 1, "log_interval_t_env": 50}, start=True)
        info = run.wait(timeout=120)
    assert info["state"] == "COMPLETED", info
    assert any("test_return_mean" in m for m in run.metrics())
