"""DecentralizedPolicy: a numpy forward of an exported policy (docs/export.md), no server needed.

>>> policy = DecentralizedPolicy("policy.npz")
>>> policy.reset(n_envs=1)
>>> actions = policy.act(obs, avail_actions)   # obs [N, obs_size] or [E, N, obs_size]
"""
import json

import numpy as np


def _relu(x):
    return np.maximum(x, 0.0)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class DecentralizedPolicy:
    """The decentralized (CADP(D)) forward of an exported agent network, in float32 numpy, with
    the recurrent state and last actions of E environments.

    Equations (core/agents/agent_network.h): x_i = [o_i | one_hot(last action) | one_hot(i)];
    e = ReLU(fc1 x); GRUCell (PyTorch gates r, z, n); CADP agents add m = ReLU(fc2 v_i) with
    v_i = att.tovalues x_i (the confidence is the identity) on the `head` path
    (Q = fc_last.2 ReLU(fc_last.0 ReLU(fc_inter.0 [h; m]))) or the `recurrent` path
    (h = GRU([e; m], h); Q = fc_last.2 ReLU(fc_last.0 h)); RNN agents: Q = fc2 h.
    A MAPPO actor (layout architecture "mappo") gives the logits of its policy in place of Q
    (_mappo_logits); act() then takes the most probable available action, on-policy's
    deterministic evaluation.
    """

    def __init__(self, path: str):
        with np.load(path) as f:
            self.layout = json.loads(bytes(f["__layout__"]).decode())
            self.tensors = {k: f[k].astype(np.float32) for k in f.files if k != "__layout__"}
        self.n_agents = self.layout["n_agents"]
        self.n_actions = self.layout["n_actions"]
        self.obs_size = self.layout["obs_size"]
        self.hidden_dim = self.layout["hidden_dim"]
        self.reset(1)

    def reset(self, n_envs: int = 1) -> None:
        """Starts new episodes in `n_envs` environments (zero hidden state, no last actions)."""
        self.hidden = np.zeros((n_envs, self.n_agents, self.hidden_dim), np.float32)
        self.last_actions = np.full((n_envs, self.n_agents), -1, np.int64)

    def _linear(self, name, x):
        y = x @ self.tensors[name + ".weight"].T
        bias = self.tensors.get(name + ".bias")
        return y if bias is None else y + bias

    def inputs(self, obs: np.ndarray) -> np.ndarray:
        e, n = obs.shape[0], self.n_agents
        parts = [obs.astype(np.float32)]
        if self.layout["input_last_action"]:
            one_hot = np.zeros((e, n, self.n_actions), np.float32)
            for (env, agent), a in np.ndenumerate(self.last_actions):
                if a >= 0:
                    one_hot[env, agent, a] = 1.0
            parts.append(one_hot)
        if self.layout["input_agent_id"]:
            parts.append(np.broadcast_to(np.eye(n, dtype=np.float32), (e, n, n)))
        return np.concatenate(parts, axis=-1)

    def _gru(self, x, h, prefix="rnn.", suffix=""):
        gi = self._linear_raw(x, prefix + "weight_ih" + suffix, prefix + "bias_ih" + suffix)
        gh = self._linear_raw(h, prefix + "weight_hh" + suffix, prefix + "bias_hh" + suffix)
        H = self.hidden_dim
        r = _sigmoid(gi[..., :H] + gh[..., :H])
        z = _sigmoid(gi[..., H:2 * H] + gh[..., H:2 * H])
        n = np.tanh(gi[..., 2 * H:] + r * gh[..., 2 * H:])
        return n + z * (h - n)

    def _linear_raw(self, x, weight, bias):
        return x @ self.tensors[weight].T + self.tensors[bias]

    def q_values(self, obs) -> np.ndarray:
        """Q [E, N, A] for observations [E, N, O] (or [N, O]); advances the recurrent state but
        not the last actions (act() records those)."""
        obs = np.asarray(obs, np.float32)
        if obs.ndim == 2:
            obs = obs[None]
        if obs.shape[0] != self.hidden.shape[0]:
            self.reset(obs.shape[0])
        x = self.inputs(obs)
        if self.layout.get("architecture", "pymarl") == "mappo":
            return self._mappo_logits(x)
        e = _relu(self._linear("fc1", x))
        if self.layout["agent_kind"] == "rnn":
            self.hidden = self._gru(e, self.hidden)
            return self._linear("fc2", self.hidden)
        m = _relu(self._linear("fc2", self._linear("att.tovalues", x)))
        if self.layout["advice_path"] == "recurrent":
            self.hidden = self._gru(np.concatenate([e, m], -1), self.hidden)
            u = self.hidden
        else:
            self.hidden = self._gru(e, self.hidden)
            u = _relu(self._linear("fc_inter.0", np.concatenate([self.hidden, m], -1)))
        return self._linear("fc_last.2", _relu(self._linear("fc_last.0", u)))

    def _layer_norm(self, name, x):
        mean = x.mean(-1, keepdims=True)
        var = ((x - mean) ** 2).mean(-1, keepdims=True)
        return (x - mean) / np.sqrt(var + 1e-5) * self.tensors[name + ".weight"] + \
            self.tensors[name + ".bias"]

    def _mappo_logits(self, x):
        """on-policy's R_Actor (and the authors' CADP-PG actor with its own values as the advice,
        use_att_v): the MLPBase, the GRU with its output LayerNorm, the action head."""
        f = self._layer_norm("base.feature_norm", x)
        f = self._layer_norm("base.mlp.fc1.2", _relu(self._linear("base.mlp.fc1.0", f)))
        f = self._layer_norm("base.mlp.fc2.0.2", _relu(self._linear("base.mlp.fc2.0.0", f)))
        if self.layout["recurrent"]:
            self.hidden = self._gru(f, self.hidden, "rnn.rnn.", "_l0")
            f = self._layer_norm("rnn.norm", self.hidden)
        if self.layout["agent_kind"] == "cadp":
            a = _relu(self._linear("fc1", self._linear("att.tovalues", x)))
            f = self._linear("fc2", np.concatenate([f, a], -1))
        return self._linear("act.action_out.linear", f)

    def act(self, obs, avail_actions=None) -> np.ndarray:
        """Greedy actions [E, N] (or [N] for a single environment's [N, O] observations) over the
        available actions; updates the recurrent state and last actions."""
        single = np.asarray(obs).ndim == 2
        q = self.q_values(obs)
        if avail_actions is not None:
            avail = np.asarray(avail_actions).reshape(q.shape)
            q = np.where(avail > 0, q, -np.inf)
        actions = q.argmax(-1)
        self.last_actions = actions.astype(np.int64)
        return actions[0] if single else actions
