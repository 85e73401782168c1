#!/usr/bin/python3
"""PyTorch oracle for the MAPPO networks of core/agents (float64).

Writes, for fixed random weights and fixed inputs: the rMAPPO actor (marlbenchmark/on-policy's
R_Actor: feature LayerNorm, MLPBase of two Linear-ReLU-LayerNorm blocks, a GRU whose output goes
through a LayerNorm, the action head), the CADP authors' CADP-PG actor (the same plus advice by
self-attention over the raw input of the agents of one environment and step, fc1 with ReLU on the
advice or on the agent's own values, fc2 on [features; advice] without activation), each with and
without the GRU; and the MAPPO critic (R_Critic). For each: the outputs, the confidence matrices
(CADP, centralized), the hidden states, and the gradient of a fixed scalar of the outputs with
respect to every parameter. The networks are written here from on-policy's and the authors'
module structure, one time step at a time over environment-major tensors, so the C++ time-major
unroll is checked against an independent formulation.

Run at test time by CTest (fixture mappo_oracle) with Debian's python3-torch; nothing it writes is
committed. Format, one tensor per record (17 significant digits):
    tensor <name> <rows> <cols>
    <rows*cols values, row-major>

Usage: mappo_oracle.py --out FILE
"""
import argparse
import sys

from fixture_writer import FixtureWriter

try:
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError as e:  # The oracle tests must fail, not pass, without the oracle.
    sys.stderr.write(f"mappo_oracle.py: PyTorch is not importable ({e}); install python3-torch\n")
    sys.exit(2)

torch.set_default_dtype(torch.float64)
torch.manual_seed(2026)

# Sizes: STEPS time steps of ENVS environments of N agents, input D, critic input C.
STEPS, ENVS, N, D, C, A = 4, 2, 3, 7, 9, 5
H, K, E = 8, 2, 4

fixture = FixtureWriter()
put = fixture.put


def randomize(module):
    """Non-trivial weights everywhere (LayerNorm affine included), so every path counts."""
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn_like(p) * 0.5)


class MLPBase(nn.Module):
    """on-policy's MLPBase with layer_N = 1 (module names as its state_dict)."""

    def __init__(self, d):
        super().__init__()
        self.feature_norm = nn.LayerNorm(d)
        self.mlp = nn.Module()
        self.mlp.fc1 = nn.Sequential(nn.Linear(d, H), nn.ReLU(), nn.LayerNorm(H))
        self.mlp.fc2 = nn.ModuleList([nn.Sequential(nn.Linear(H, H), nn.ReLU(), nn.LayerNorm(H))])

    def forward(self, x):
        x = self.mlp.fc1(self.feature_norm(x))
        return self.mlp.fc2[0](x)


class RNNLayer(nn.Module):
    def __init__(self):
        super().__init__()
        self.rnn = nn.GRU(H, H, num_layers=1)
        self.norm = nn.LayerNorm(H)

    def forward(self, x, h):  # x [R, H], h [R, H]
        out, h = self.rnn(x.unsqueeze(0), h.unsqueeze(0))
        return self.norm(out.squeeze(0)), h.squeeze(0)


class SelfAttention(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.tokeys = nn.Linear(d, K * E, bias=False)
        self.toqueries = nn.Linear(d, K * E, bias=False)
        self.tovalues = nn.Linear(d, K * E, bias=False)

    def forward(self, x):  # x [b, n, d] -> z [b*n, K*E], c [b, K, n, n], v [b*n, K*E]
        b, n, _ = x.shape
        split = lambda y: y.view(b, n, K, E).transpose(1, 2)
        q = split(self.toqueries(x)) / E ** 0.25
        k = split(self.tokeys(x)) / E ** 0.25
        v = split(self.tovalues(x))
        c = torch.softmax(q @ k.transpose(2, 3), dim=-1)
        z = (c @ v).transpose(1, 2).reshape(b * n, K * E)
        return z, c, self.tovalues(x).reshape(b * n, K * E)


class Actor(nn.Module):
    def __init__(self, cadp, recurrent):
        super().__init__()
        self.cadp, self.recurrent = cadp, recurrent
        self.base = MLPBase(D)
        if recurrent:
            self.rnn = RNNLayer()
        if cadp:
            self.att = SelfAttention(D)
            self.fc1 = nn.Linear(K * E, H)
            self.fc2 = nn.Linear(2 * H, H)
        self.act = nn.Module()
        self.act.action_out = nn.Module()
        self.act.action_out.linear = nn.Linear(H, A)

    def forward(self, x, h, decentralized):  # x [ENVS, N, D], h [ENVS*N, H]
        flat = x.reshape(-1, D)
        f = self.base(flat)
        if self.recurrent:
            f, h = self.rnn(f, h)
        c = None
        if self.cadp:
            z, c, v = self.att(x)
            a = F.relu(self.fc1(v if decentralized else z))
            f = self.fc2(torch.cat([f, a], dim=-1))
        return self.act.action_out.linear(f), h, c


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.base = MLPBase(C)
        self.rnn = RNNLayer()
        self.v_out = nn.Linear(H, 1)

    def forward(self, x, h):
        f, h = self.rnn(self.base(x), h)
        return self.v_out(f), h


def put_modules(key, module):
    for name, p in module.state_dict().items():
        put(f"{key}.{name}", p)


def put_grads(key, module):
    for name, p in module.named_parameters():
        put(f"{key}.grad.{name}", p.grad)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    x = torch.randn(STEPS, ENVS, N, D)
    h0 = torch.randn(ENVS * N, H) * 0.5
    put("x", x.reshape(-1, D))  # time-major rows (t*ENVS + e)*N + i
    put("h0", h0)
    out_weight = torch.randn(STEPS, ENVS * N, A)
    hidden_weight = torch.randn(STEPS, ENVS * N, H)
    put("out_weight", out_weight.reshape(-1, A))
    put("hidden_weight", hidden_weight.reshape(-1, H))

    for cadp in (False, True):
        for recurrent in (True, False):
            key = f"actor_{'cadp' if cadp else 'plain'}_{'rnn' if recurrent else 'mlp'}"
            actor = Actor(cadp, recurrent)
            randomize(actor)
            put_modules(key, actor)
            for decentralized in ((False, True) if cadp else (True,)):
                mode = "d" if decentralized else "c"
                actor.zero_grad()
                h = h0.clone()
                logits, hiddens, confidences = [], [], []
                for t in range(STEPS):
                    out, h, c = actor(x[t], h, decentralized)
                    logits.append(out)
                    hiddens.append(h)
                    if c is not None:
                        confidences.append(c)
                logits = torch.stack(logits)
                hiddens = torch.stack(hiddens)
                put(f"{key}.{mode}.logits", logits.reshape(-1, A))
                if recurrent:
                    put(f"{key}.{mode}.hidden", hiddens.reshape(-1, H))
                if cadp and not decentralized:
                    put(f"{key}.{mode}.confidence", torch.stack(confidences).reshape(-1, N))
                scalar = (logits * out_weight).sum()
                if recurrent:
                    scalar = scalar + (hiddens * hidden_weight).sum()
                scalar.backward()
                put(f"{key}.{mode}.scalar", scalar)
                for name, p in actor.named_parameters():
                    # A decentralized forward never reads the queries and keys.
                    g = p.grad if p.grad is not None else torch.zeros_like(p)
                    put(f"{key}.{mode}.grad.{name}", g)

    xc = torch.randn(STEPS, ENVS * N, C)
    put("critic.x", xc.reshape(-1, C))
    critic = Critic()
    randomize(critic)
    put_modules("critic", critic)
    h = h0.clone()
    values, hiddens = [], []
    for t in range(STEPS):
        v, h = critic(xc[t], h)
        values.append(v)
        hiddens.append(h)
    values, hiddens = torch.stack(values), torch.stack(hiddens)
    put("critic.value", values.reshape(-1, 1))
    put("critic.hidden", hiddens.reshape(-1, H))
    value_weight = torch.randn(STEPS, ENVS * N, 1)
    put("critic.value_weight", value_weight.reshape(-1, 1))
    ((values * value_weight).sum() + (hiddens * hidden_weight).sum()).backward()
    put_grads("critic", critic)

    fixture.write(args.out)


if __name__ == "__main__":
    main()
