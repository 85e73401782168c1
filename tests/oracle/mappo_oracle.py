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


def as_float32(t):
    """The C++ Rollout holds float32; keep its inputs exactly representable."""
    return t.float().double()


# One PPO update (ppo_case): a rollout of L steps of the ENVS environments.
L, CHUNK, GAMMA, LAMBDA, CLIP, ENTROPY, VALUE_COEF, HUBER, PRUNE_W = 6, 4, 0.99, 0.95, 0.2, 0.01, 1.0, 0.5, 0.7


def huber(e, delta):
    a = e.abs()
    return torch.where(a <= delta, e * e / 2, delta * (a - delta / 2))


def ppo_case():
    """One minibatch of all chunks of a rollout, as on-policy's R_MAPPO.ppo_update computes it:
    GAE over de-normalised values, advantages normalised over the alive entries, ValueNorm's update
    on the minibatch's returns, the clipped surrogate with the masked entropy and the pruning loss,
    the clipped Huber value loss; written per chunk and step, independently of the C++ layout.
    Environment 0's episode ends at step 2 (a new one starts at 3); environment 1's at step 5, its
    agent 2 is dead from step 2 on."""
    actor = Actor(cadp=True, recurrent=True)
    critic = Critic()
    randomize(actor)
    randomize(critic)
    put_modules("ppo.actor", actor)
    put_modules("ppo.critic", critic)
    ax = as_float32(torch.randn(L + 1, ENVS, N, D))
    cx = as_float32(torch.randn(L + 1, ENVS, N, C))
    avail = (torch.rand(L + 1, ENVS, N, A) < 0.6).double()
    avail[..., 0] = 1.0
    avail[2:, 1, 2] = torch.tensor([1.0, 0, 0, 0, 0])
    starts = torch.zeros(L, ENVS)
    starts[3, 0] = 1
    next_masks = torch.ones(L, ENVS)
    next_masks[2, 0] = 0
    next_masks[5, 1] = 0
    ah = as_float32(torch.randn(L + 1, ENVS, N, H) * 0.5)
    ch = as_float32(torch.randn(L + 1, ENVS, N, H) * 0.5)
    ah[3, 0] = 0
    ch[3, 0] = 0
    values = as_float32(torch.randn(L + 1, ENVS, N))
    rewards = as_float32(torch.rand(L, ENVS))
    actions = torch.zeros(L, ENVS, N, dtype=torch.long)
    for t in range(L):
        for e in range(ENVS):
            for i in range(N):
                choices = torch.nonzero(avail[t, e, i]).flatten()
                actions[t, e, i] = choices[torch.randint(len(choices), (1,))]

    # 1. GAE with a fresh ValueNorm (mean 0, variance 1e-2: D(v) = 0.1 v), per (env, agent).
    denorm = values * 0.1
    adv = torch.zeros(L, ENVS, N)
    last = torch.zeros(ENVS, N)
    for t in reversed(range(L)):
        m = next_masks[t].unsqueeze(-1)
        delta = rewards[t].unsqueeze(-1) + GAMMA * denorm[t + 1] * m - denorm[t]
        last = delta + GAMMA * LAMBDA * m * last
        adv[t] = last
    returns = adv + denorm[:L]
    alive = 1.0 - ((avail[:L, ..., 1:].sum(-1) == 0) & (avail[:L, ..., 0] == 1)).double()
    mu = (adv * alive).sum() / alive.sum()
    sigma = (((adv - mu) ** 2 * alive).sum() / alive.sum()).sqrt()
    norm_adv = (adv - mu) / (sigma + 1e-5)
    put("ppo.returns", returns.reshape(-1, 1))
    put("ppo.advantages", norm_adv.reshape(-1, 1))

    # 2. The chunks: never across an episode start, at most CHUNK steps.
    chunks = [(0, 0, 3), (0, 3, 3), (1, 0, 4), (1, 4, 2)]

    # 3. ValueNorm's update on the minibatch's returns (read as float32, as the learner's).
    r32 = returns.float().double()
    beta = 0.99999
    run_mean = (1 - beta) * r32.mean()
    run_sq = (1 - beta) * (r32 ** 2).mean()
    debias = 1 - beta
    vn_mean = run_mean / debias
    vn_var = torch.clamp(run_sq / debias - vn_mean ** 2, min=1e-2)
    put("ppo.value_norm.mean", vn_mean)
    put("ppo.value_norm.variance", vn_var)
    targets = (returns - vn_mean) / vn_var.sqrt()

    def actor_pass():
        logps, ents, prune, masks = [], [], [], []
        for e, start, length in chunks:
            h = ah[start, e]
            for k in range(length):
                t = start + k
                logits, h, c = actor(ax[t, e].unsqueeze(0), h, decentralized=False)
                logits = logits.masked_fill(avail[t, e] == 0, -1e10)
                logp = torch.log_softmax(logits, dim=-1)
                logps.append(logp.gather(1, actions[t, e].unsqueeze(1)).squeeze(1))
                ents.append(-(logp.exp() * logp).sum(-1))
                diag = torch.diagonal(c[0], dim1=-2, dim2=-1)  # [K, N]
                prune.append(-torch.log(diag + 1e-8).sum() / (K * N * N))
                masks.append(alive[t, e])
        return torch.cat(logps), torch.cat(ents), torch.stack(prune), torch.cat(masks)

    with torch.no_grad():
        logp_now, _, _, _ = actor_pass()
    old = as_float32(logp_now + 0.15 * torch.randn_like(logp_now))
    # The old log-probs in rollout order [L, ENVS, N] (entries outside the chunks: none).
    old_full = torch.zeros(L, ENVS, N)
    pos = 0
    for e, start, length in chunks:
        for k in range(length):
            old_full[start + k, e] = old[pos:pos + N]
            pos += N

    logp, ent, prune, mask = actor_pass()
    ratio = (logp - old).exp()
    a_flat = torch.cat([norm_adv[s + k, e] for e, s, n in chunks for k in range(n)])
    surrogate = torch.min(ratio * a_flat, torch.clamp(ratio, 1 - CLIP, 1 + CLIP) * a_flat)
    policy_loss = -(surrogate * mask).sum() / mask.sum()
    entropy = (ent * mask).sum() / mask.sum()
    pruning = prune.mean()
    actor_loss = policy_loss - ENTROPY * entropy + PRUNE_W * pruning

    v_new, v_old, tgt = [], [], []
    for e, start, length in chunks:
        h = ch[start, e]
        for k in range(length):
            t = start + k
            v, h = critic(cx[t, e], h)
            v_new.append(v.squeeze(-1))
            v_old.append(values[t, e])
            tgt.append(targets[t, e])
    v_new, v_old, tgt = torch.cat(v_new), torch.cat(v_old), torch.cat(tgt)
    v_clip = v_old + torch.clamp(v_new - v_old, -CLIP, CLIP)
    value_loss = VALUE_COEF * torch.max(huber(tgt - v_new, HUBER), huber(tgt - v_clip, HUBER)).mean()
    actor.zero_grad()
    critic.zero_grad()
    (actor_loss + value_loss).backward()

    put("ppo.rollout.actor_x", ax.reshape(-1, D))
    put("ppo.rollout.critic_x", cx.reshape(-1, C))
    put("ppo.rollout.avail", avail.reshape(-1, A))
    put("ppo.rollout.actor_h", ah.reshape(-1, H))
    put("ppo.rollout.critic_h", ch.reshape(-1, H))
    put("ppo.rollout.values", values.reshape(-1, 1))
    put("ppo.rollout.actions", actions.double().reshape(-1, 1))
    put("ppo.rollout.log_probs", old_full.reshape(-1, 1))
    put("ppo.rollout.rewards", rewards.reshape(-1, 1))
    put("ppo.rollout.next_masks", next_masks.reshape(-1, 1))
    put("ppo.rollout.starts", starts.reshape(-1, 1))
    put("ppo.policy_loss", policy_loss)
    put("ppo.entropy", entropy)
    put("ppo.pruning_loss", pruning)
    put("ppo.value_loss", value_loss)
    for key, module in (("actor", actor), ("critic", critic)):
        for name, p in module.named_parameters():
            put(f"ppo.grad.{key}.{name}", p.grad)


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

    ppo_case()
    fixture.write(args.out)


if __name__ == "__main__":
    main()
