#!/usr/bin/python3
"""PyTorch oracle for core/agents, core/mixers and core/learners (float64).

Writes, for fixed random weights and a fixed padded batch of episodes: the CADP agent's Q-values
and confidence matrices (both advice paths, centralized and decentralized), and for six learner
set-ups (CADP-QMIX; with PyMARL2 hypernetworks; with TD(lambda) targets; without double Q;
CADP-QPLEX as the CADP authors' dmaq_qatten; CADP-QPLEX as the QPLEX paper's general DMAQer with
deep advantage hypernetworks) one learner loss (TD loss + pruning_weight * pruning loss, + QPLEX's
attention regularizer) and its gradient with respect to every agent and mixer parameter; then the
same for the other value-decomposition learners: OW-QMIX and CW-QMIX (oxwhirl/wqmix's
max_q_learner: the weighted QMIX loss and Q-hat*'s loss) and QTRAN-base (PyMARL's qtran_learner:
L_td, L_opt, L_nopt; with and without double Q, small and big networks). The
target networks are perturbed copies of the online ones, so the test sees which network each part
of the target reads. The networks are written here from the CADP authors' and PyMARL's equations
(cadp-reference.md sections 1-4) the way PyMARL runs them: one time step at a time over
batch-major tensors, so the C++ time-major unroll is checked against an independent formulation.

Run at test time by CTest (fixture learner_oracle) with Debian's python3-torch; nothing it writes
is committed. Format, one tensor per record (17 significant digits):
    tensor <name> <rows> <cols>
    <rows*cols values, row-major>

Usage: learner_oracle.py --out FILE
"""
import argparse
import copy
import math
import sys

from fixture_writer import FixtureWriter

try:
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError as e:  # The oracle tests must fail, not pass, without the oracle.
    sys.stderr.write(f"learner_oracle.py: PyTorch is not importable ({e}); install python3-torch\n")
    sys.exit(2)

torch.set_default_dtype(torch.float64)
torch.manual_seed(2024)

# Sizes (small, so the fixture stays small; every code path is exercised).
B, T, N, A, O, S, UNIT = 3, 4, 3, 4, 5, 8, 2
H, K, E = 8, 2, 4
GAMMA, PRUNE_W = 0.99, 0.7

fixture = FixtureWriter()
put = fixture.put


def as_float32(t):
    """The C++ EpisodeBatch holds float32; keep the inputs exactly representable."""
    return t.float().double()


# ---------------------------------------------------------------------------------------------
# The batch: episode 0 runs the whole T steps without a terminal (bootstraps at T), episode 1
# ends (terminated) after 2 steps, episode 2 after T steps. Padding holds junk that must not count.
lengths, terminal = [T, 2, T], [False, True, True]
obs = as_float32(torch.randn(B, T + 1, N, O))
state = as_float32(torch.randn(B, T + 1, S))
avail = (torch.rand(B, T + 1, N, A) < 0.7).double()
avail[..., 0] = 1.0  # at least one action available everywhere
actions = torch.zeros(B, T, N, dtype=torch.long)
reward = torch.zeros(B, T)
terminated = torch.zeros(B, T)
filled = torch.zeros(B, T)
for b in range(B):
    for t in range(T):
        for i in range(N):
            choices = torch.nonzero(avail[b, t, i]).flatten()
            actions[b, t, i] = choices[torch.randint(len(choices), (1,))]
        if t < lengths[b]:
            filled[b, t] = 1
            reward[b, t] = as_float32(torch.rand(()))
            if terminal[b] and t == lengths[b] - 1:
                terminated[b, t] = 1
        else:
            reward[b, t] = 5.0  # junk in padding
put("batch.obs", obs.reshape(-1, O))
put("batch.state", state.reshape(-1, S))
put("batch.avail", avail.reshape(-1, A))
put("batch.actions", actions.double().reshape(-1, N))
put("batch.reward", reward)
put("batch.terminated", terminated)
put("batch.filled", filled)


def agent_inputs(acts=None):
    """[B, T+1, N, O + A + N]: obs, previous action one-hot (zeros at t = 0), agent id."""
    acts = actions if acts is None else acts
    last = torch.zeros(B, T + 1, N, A)
    last[:, 1:] = F.one_hot(acts, A).double()
    ids = torch.eye(N).expand(B, T + 1, N, N)
    return torch.cat([obs, last, ids], dim=-1)


D_IN = O + A + N


# ---------------------------------------------------------------------------------------------
class SelfAttention(nn.Module):
    """The CADP authors' advice block: bias-free q/k/v of the agent input, E^(1/4) scaling."""

    def __init__(self, d, heads, embed):
        super().__init__()
        self.heads, self.embed = heads, embed
        self.toqueries = nn.Linear(d, heads * embed, bias=False)
        self.tokeys = nn.Linear(d, heads * embed, bias=False)
        self.tovalues = nn.Linear(d, heads * embed, bias=False)

    def forward(self, x):  # x [b, n, d]
        b, n, _ = x.shape
        split = lambda y: y.view(b, n, self.heads, self.embed).transpose(1, 2)  # [b, K, n, E]
        q = split(self.toqueries(x)) / self.embed ** 0.25
        k = split(self.tokeys(x)) / self.embed ** 0.25
        v = split(self.tovalues(x))
        c = torch.softmax(q @ k.transpose(2, 3), dim=-1)  # [b, K, n, n]
        z = (c @ v).transpose(1, 2).reshape(b * n, self.heads * self.embed)
        return z, c, self.tovalues(x).reshape(b * n, -1)


class CadpAgent(nn.Module):
    def __init__(self, path):
        super().__init__()
        self.path = path
        self.fc1 = nn.Linear(D_IN, H)
        self.rnn = nn.GRUCell(H if path == "head" else 2 * H, H)
        self.att = SelfAttention(D_IN, K, E)
        self.fc2 = nn.Linear(K * E, H)
        if path == "head":
            self.fc_inter = nn.Sequential(nn.Linear(2 * H, H), nn.ReLU())
        self.fc_last = nn.Sequential(nn.Linear(H, H), nn.ReLU(), nn.Linear(H, A))

    def forward(self, x, h, decentralized):  # x [b, n, d], h [b*n, H]
        b, n, d = x.shape
        e = F.relu(self.fc1(x.reshape(-1, d)))
        z, c, v = self.att(x)
        m = F.relu(self.fc2(v if decentralized else z))
        if self.path == "head":
            h = self.rnn(e, h)
            u = self.fc_inter(torch.cat([h, m], dim=-1))
        else:
            h = self.rnn(torch.cat([e, m], dim=-1), h)
            u = h
        return self.fc_last(u).view(b, n, A), h, c


def unroll(agent, decentralized=False):
    x = agent_inputs()
    h = torch.zeros(B * N, H)
    qs, cs = [], []
    for t in range(T + 1):
        q, h, c = agent(x[:, t], h, decentralized)
        qs.append(q)
        cs.append(c)
    return torch.stack(qs, dim=1), torch.stack(cs, dim=1)  # [B, T+1, N, A], [B, T+1, K, N, N]


class QMixer(nn.Module):
    """PyMARL's QMixer; hypernet_layers 2 as PyMARL2."""

    def __init__(self, embed, hypernet_layers, hypernet_embed):
        super().__init__()
        self.embed = embed
        if hypernet_layers == 1:
            self.hyper_w_1 = nn.Linear(S, embed * N)
            self.hyper_w_final = nn.Linear(S, embed)
        else:
            self.hyper_w_1 = nn.Sequential(nn.Linear(S, hypernet_embed), nn.ReLU(),
                                           nn.Linear(hypernet_embed, embed * N))
            self.hyper_w_final = nn.Sequential(nn.Linear(S, hypernet_embed), nn.ReLU(),
                                               nn.Linear(hypernet_embed, embed))
        self.hyper_b_1 = nn.Linear(S, embed)
        self.V = nn.Sequential(nn.Linear(S, embed), nn.ReLU(), nn.Linear(embed, 1))

    def forward(self, qs, states):  # [b, t, N], [b, t, S] -> [b, t, 1]
        bs = qs.shape[0]
        s = states.reshape(-1, S)
        q = qs.reshape(-1, 1, N)
        w1 = torch.abs(self.hyper_w_1(s)).view(-1, N, self.embed)
        b1 = self.hyper_b_1(s).view(-1, 1, self.embed)
        hidden = F.elu(torch.bmm(q, w1) + b1)
        w_final = torch.abs(self.hyper_w_final(s)).view(-1, self.embed, 1)
        v = self.V(s).view(-1, 1, 1)
        return (torch.bmm(hidden, w_final) + v).view(bs, -1, 1), None


class QattenWeight(nn.Module):
    def __init__(self, embed, heads, hyper):
        super().__init__()
        self.embed, self.heads = embed, heads
        self.key_extractors = nn.ModuleList(
            [nn.Linear(UNIT, embed, bias=False) for _ in range(heads)])
        self.selector_extractors = nn.ModuleList([
            nn.Sequential(nn.Linear(S, hyper), nn.ReLU(), nn.Linear(hyper, embed, bias=False))
            for _ in range(heads)])
        self.V = nn.Sequential(nn.Linear(S, embed), nn.ReLU(), nn.Linear(embed, 1))

    def forward(self, s):  # s [R, S] -> w [R, N], v [R, 1], regularizer
        units = s[:, :UNIT * N].reshape(-1, N, UNIT)
        w, reg = 0, 0
        for key, sel in zip(self.key_extractors, self.selector_extractors):
            logits = torch.einsum("re,rne->rn", sel(s), key(units))
            w = w + torch.softmax(logits / math.sqrt(self.embed), dim=1)
            reg = reg + (logits ** 2).mean()
        return w, self.V(s), reg


def extractor(d_in, d_out, layers, embed):
    """DMAQ_SI_Weight's extractors: one Linear, or `layers` Linears with ReLUs between."""
    if layers == 1:
        return nn.Linear(d_in, d_out)
    sizes = [d_in] + [embed] * (layers - 1) + [d_out]
    modules = []
    for k in range(layers):
        modules.append(nn.Linear(sizes[k], sizes[k + 1]))
        if k < layers - 1:
            modules.append(nn.ReLU())
    return nn.Sequential(*modules)


class SiWeight(nn.Module):
    def __init__(self, kernels, layers=1, embed=0):
        super().__init__()
        self.key_extractors = nn.ModuleList(
            [extractor(S, 1, layers, embed) for _ in range(kernels)])
        self.agents_extractors = nn.ModuleList(
            [extractor(S, N, layers, embed) for _ in range(kernels)])
        self.action_extractors = nn.ModuleList(
            [extractor(S + N * A, N, layers, embed) for _ in range(kernels)])

    def forward(self, s, onehot):
        data = torch.cat([s, onehot], dim=1)
        total = 0
        for k, ag, ac in zip(self.key_extractors, self.agents_extractors, self.action_extractors):
            total = total + (torch.abs(k(s)) + 1e-10) * torch.sigmoid(ag(s)) * torch.sigmoid(ac(data))
        return total


class QplexMixer(nn.Module):
    """DMAQ with Qatten weights (the CADP authors' dmaq_qatten, is_minus_one, state_bias)."""

    def __init__(self, embed, heads, hyper, kernels, reg_coef):
        super().__init__()
        self.reg_coef = reg_coef
        self.attention_weight = QattenWeight(embed, heads, hyper)
        self.si_weight = SiWeight(kernels)

    def forward(self, qs, states, onehot, max_q):  # [b, t, N], [b, t, S], [b, t, N*A], [b, t, N]
        bs = qs.shape[0]
        s = states.reshape(-1, S)
        w, v, reg = self.attention_weight(s)
        w = w + 1e-10
        v = v.repeat(1, N) / N
        q = w * qs.reshape(-1, N) + v
        max_q = w * max_q.reshape(-1, N) + v
        adv_q = (q - max_q).detach()
        lam = self.si_weight(s, onehot.reshape(-1, N * A))
        q_tot = q.sum(dim=1) + (adv_q * (lam - 1.0)).sum(dim=1)
        return q_tot.view(bs, -1, 1), self.reg_coef * reg


class QplexGeneralMixer(nn.Module):
    """The QPLEX paper's general DMAQer (dmaq_general, the matrix-game configuration): w =
    |hyper_w_final(s)| + 1e-10 and v = V(s) per agent, applied with weighted_head; deep
    DMAQ_SI_Weight extractors; no regularizer."""

    def __init__(self, hyper, kernels, adv_layers, adv_embed):
        super().__init__()
        self.hyper_w_final = nn.Sequential(nn.Linear(S, hyper), nn.ReLU(), nn.Linear(hyper, N))
        self.V = nn.Sequential(nn.Linear(S, hyper), nn.ReLU(), nn.Linear(hyper, N))
        self.si_weight = SiWeight(kernels, adv_layers, adv_embed)

    def forward(self, qs, states, onehot, max_q):
        bs = qs.shape[0]
        s = states.reshape(-1, S)
        w = torch.abs(self.hyper_w_final(s)) + 1e-10
        v = self.V(s)
        q = w * qs.reshape(-1, N) + v
        max_q = w * max_q.reshape(-1, N) + v
        adv_q = (q - max_q).detach()
        lam = self.si_weight(s, onehot.reshape(-1, N * A))
        q_tot = q.sum(dim=1) + (adv_q * (lam - 1.0)).sum(dim=1)
        return q_tot.view(bs, -1, 1), None


class RnnAgent(nn.Module):
    """PyMARL's RNNAgent: fc1-ReLU-GRUCell-fc2 (the agent of QTRAN and Weighted QMIX, and
    wqmix's central_rnn agent)."""

    def __init__(self, hidden):
        super().__init__()
        self.hidden = hidden
        self.fc1 = nn.Linear(D_IN, hidden)
        self.rnn = nn.GRUCell(hidden, hidden)
        self.fc2 = nn.Linear(hidden, A)

    def forward(self, x, h):  # x [b, n, d], h [b*n, H]
        b, n, d = x.shape
        h = self.rnn(F.relu(self.fc1(x.reshape(-1, d))), h)
        return self.fc2(h).view(b, n, A), h


def rnn_unroll(agent, acts=None):
    """Q-values [B, T+1, N, A] and the GRU state after each step [B, T+1, N, H]."""
    x = agent_inputs(acts)
    h = torch.zeros(B * N, agent.hidden)
    qs, hs = [], []
    for t in range(T + 1):
        q, h = agent(x[:, t], h)
        qs.append(q)
        hs.append(h.view(B, N, -1))
    return torch.stack(qs, dim=1), torch.stack(hs, dim=1)


class CentralFF(nn.Module):
    """Weighted QMIX's unrestricted Q-hat* mixer (wqmix's central_mixer ff): an MLP of
    [state, per-agent utilities] plus V(state), no hypernetworks and no abs."""

    def __init__(self, embed):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(S + N, embed), nn.ReLU(), nn.Linear(embed, embed),
                                 nn.ReLU(), nn.Linear(embed, embed), nn.ReLU(),
                                 nn.Linear(embed, 1))
        self.V = nn.Sequential(nn.Linear(S, embed), nn.ReLU(), nn.Linear(embed, 1))

    def forward(self, qs, states):  # [b, t, N], [b, t, S] -> [b, t, 1]
        bs = qs.shape[0]
        s = states.reshape(-1, S)
        return (self.net(torch.cat([s, qs.reshape(-1, N)], dim=1)) + self.V(s)).view(bs, -1, 1)


class QtranBase(nn.Module):
    """QTRAN-base's joint network as PyMARL's qtran_base / qtran_paper: per-agent encodings of
    [GRU state, action one-hot] summed over agents, Q_jt over [state, sum], V_jt over the state."""

    def __init__(self, embed, hidden, big=False):
        super().__init__()
        def mlp(d_in):
            layers = [nn.Linear(d_in, embed), nn.ReLU(), nn.Linear(embed, embed), nn.ReLU()]
            if big:
                layers += [nn.Linear(embed, embed), nn.ReLU()]
            return nn.Sequential(*layers, nn.Linear(embed, 1))
        self.Q = mlp(S + hidden + A)
        self.V = mlp(S)
        d = hidden + A
        self.action_encoding = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, d))

    def forward(self, states, hidden, onehot):  # [b, t, S], [b, t, N, H], [b, t, N, A]
        rows = states.shape[0] * states.shape[1]
        enc = self.action_encoding(torch.cat([hidden.reshape(rows, N, -1),
                                              onehot.reshape(rows, N, A)], dim=2)
                                   .reshape(rows * N, -1)).reshape(rows, N, -1).sum(dim=1)
        s = states.reshape(rows, S)
        return self.Q(torch.cat([s, enc], dim=1)), self.V(s)  # [rows, 1] each


def perturbed_copy(module, scale=0.3):
    """The target network: a copy of the online one moved off it, so that a learner reading the
    wrong network (an online argmax taken from the target, a target value from the online net)
    gives another loss."""
    target = copy.deepcopy(module)
    with torch.no_grad():
        for p in target.parameters():
            p.add_(scale * torch.randn_like(p))
    return target


def td_lambda_targets(target_tot, mask, td_lambda):
    """PyMARL2's build_td_lambda_targets on the target Q_tot of slots 1..T (every episode of this
    batch either runs all T steps or ends in a terminal step, where PyMARL2's recursion and ours
    agree)."""
    qs = torch.cat([torch.zeros(B, 1, 1), target_tot], dim=1)  # slots 0..T
    ret = torch.zeros(B, T + 1, 1)
    ret[:, -1] = qs[:, -1] * (1 - terminated.sum(dim=1, keepdim=True))
    for t in range(T - 1, -1, -1):
        ret[:, t] = td_lambda * GAMMA * ret[:, t + 1] + mask[:, t].unsqueeze(1) * (
            reward[:, t].unsqueeze(1)
            + (1 - td_lambda) * GAMMA * qs[:, t + 1] * (1 - terminated[:, t].unsqueeze(1)))
    return ret[:, :-1]


def learner_loss(agent, mixer, target_agent, target_mixer, normalization, td_lambda=0.0,
                 double_q=True):
    """One PyMARL learner loss (q_learner_teacher / qplex_learner_teacher semantics, with the
    pruning term applied to QPLEX too); td_lambda > 0 uses PyMARL2's TD(lambda) targets; double_q
    takes the next action from the online network, else from the target's own argmax."""
    mac_out, conf = unroll(agent)
    with torch.no_grad():
        target_out, _ = unroll(target_agent)
    chosen = torch.gather(mac_out[:, :-1], 3, actions.unsqueeze(3)).squeeze(3)  # [B, T, N]
    detached = mac_out.clone().detach()
    detached[avail == 0] = -9999999
    target_out = target_out[:, 1:].clone()
    target_out[avail[:, 1:] == 0] = -9999999
    cur_max = (detached[:, 1:] if double_q else target_out).max(dim=3, keepdim=True)[1]
    target_chosen = torch.gather(target_out, 3, cur_max).squeeze(3)
    mask = filled.clone()
    mask[:, 1:] = mask[:, 1:] * (1 - terminated[:, :-1])
    reg = None
    if isinstance(mixer, (QplexMixer, QplexGeneralMixer)):
        onehot = F.one_hot(actions, A).double().reshape(B, T, N * A)
        max_q = detached[:, :-1].max(dim=3)[0]
        q_tot, reg = mixer(chosen, state[:, :-1], onehot, max_q)
        with torch.no_grad():
            next_onehot = F.one_hot(cur_max.squeeze(3), A).double().reshape(B, T, N * A)
            target_tot, _ = target_mixer(target_chosen, state[:, 1:], next_onehot,
                                         target_out.max(dim=3)[0])
    else:
        q_tot, _ = mixer(chosen, state[:, :-1])
        with torch.no_grad():
            target_tot, _ = target_mixer(target_chosen, state[:, 1:])
    if td_lambda > 0:
        y = td_lambda_targets(target_tot, mask, td_lambda)
    else:
        y = reward.unsqueeze(2) + GAMMA * (1 - terminated.unsqueeze(2)) * target_tot
    td = (q_tot - y.detach()) * mask.unsqueeze(2)
    td_loss = (td ** 2).sum() / mask.sum()
    # Pruning loss per valid transition: norm * sum_k sum_i -log(c^k_ii + 1e-8).
    diag = torch.diagonal(conf[:, :-1], dim1=3, dim2=4)  # [B, T, K, N]
    norm = 1.0 / (K * N * N) if normalization == "mean_entries" else 1.0 / K
    per_step = -torch.log(diag + 1e-8).sum(dim=(2, 3)) * norm
    pruning = (per_step * mask).sum() / mask.sum()
    loss = td_loss + PRUNE_W * pruning
    if reg is not None:
        loss = loss + reg
    return loss, td_loss, pruning


def loss_mask():
    mask = filled.clone()
    mask[:, 1:] = mask[:, 1:] * (1 - terminated[:, :-1])
    return mask


def max_q_loss(nets, optimistic, alpha, qmix_coef, central_coef, acts):
    """oxwhirl/wqmix's max_q_learner loss (double Q, 1-step targets): Q_tot regressed with
    weights w onto y from the target Q-hat* at the QMIX agents' greedy actions, Q-hat* onto y."""
    agent, mixer, central_agent, central_mixer, target_central_agent, target_central_mixer = nets
    mac_out, _ = rnn_unroll(agent, acts)
    chosen = torch.gather(mac_out[:, :-1], 3, acts.unsqueeze(3)).squeeze(3)
    detached = mac_out.clone().detach()
    detached[avail == 0] = -9999999
    cur_max = detached.max(dim=3, keepdim=True)[1]  # [B, T+1, N, 1]
    central_out, _ = rnn_unroll(central_agent, acts)
    central_chosen = torch.gather(central_out[:, :-1], 3, acts.unsqueeze(3)).squeeze(3)
    with torch.no_grad():
        target_central_out, _ = rnn_unroll(target_central_agent, acts)
        target_central_out[avail == 0] = -9999999
        target_max = torch.gather(target_central_out, 3, cur_max).squeeze(3)  # [B, T+1, N]
        target_next = target_central_mixer(target_max[:, 1:], state[:, 1:])
        max_action_qtot = target_central_mixer(target_max[:, :-1], state[:, :-1])
    q_tot, _ = mixer(chosen, state[:, :-1])
    y = reward.unsqueeze(2) + GAMMA * (1 - terminated.unsqueeze(2)) * target_next
    mask = loss_mask().unsqueeze(2)
    td = q_tot - y.detach()
    central_q = central_mixer(central_chosen, state[:, :-1])
    central_loss = (((central_q - y.detach()) * mask) ** 2).sum() / mask.sum()
    ws = torch.ones_like(td) * alpha
    is_max = (acts == cur_max[:, :-1].squeeze(3)).min(dim=2)[0].unsqueeze(2)  # [B, T, 1]
    larger = y > max_action_qtot
    if optimistic:
        ws = torch.where(td < 0, torch.ones_like(td), ws)
    else:
        ws = torch.where(is_max | larger, torch.ones_like(td), ws)
    qmix_loss = (ws.detach() * (td * mask) ** 2).sum() / mask.sum()
    loss = qmix_coef * qmix_loss + central_coef * central_loss
    valid = mask.bool()
    return loss, qmix_loss, central_loss, ws[valid], is_max[valid], larger[valid], td[valid]


def qtran_loss(nets, double_q, lambda_opt, lambda_nopt):
    """PyMARL's qtran_learner loss (qtran_base, qtran_paper): L_td + lambda_opt L_opt +
    lambda_nopt L_nopt."""
    agent, mixer, target_agent, target_mixer = nets
    mac_out, hidden = rnn_unroll(agent)
    with torch.no_grad():
        target_out, target_hidden = rnn_unroll(target_agent)
    chosen = torch.gather(mac_out[:, :-1], 3, actions.unsqueeze(3)).squeeze(3)
    target_out[avail == 0] = -9999999
    maxs = mac_out.clone()
    maxs[avail == 0] = -9999999
    target_max_actions = target_out.max(dim=3, keepdim=True)[1]
    max_q, max_actions = maxs.max(dim=3, keepdim=True)
    q_jt, v = mixer(state[:, :-1], hidden[:, :-1], F.one_hot(actions, A).double())
    next_actions = max_actions if double_q else target_max_actions
    next_onehot = torch.zeros(B, T + 1, N, A).scatter(3, next_actions, 1)
    with torch.no_grad():
        target_q_jt, _ = target_mixer(state[:, 1:], target_hidden[:, 1:], next_onehot[:, 1:])
    y = reward.reshape(-1, 1) + GAMMA * (1 - terminated.reshape(-1, 1)) * target_q_jt
    m = loss_mask().reshape(-1, 1)
    td_loss = (((q_jt - y.detach()) * m) ** 2).sum() / m.sum()
    greedy_onehot = torch.zeros(B, T + 1, N, A).scatter(3, max_actions, 1)
    max_q_jt, _ = mixer(state[:, :-1], hidden[:, :-1], greedy_onehot[:, :-1])
    opt = max_q[:, :-1].sum(dim=2).reshape(-1, 1) - max_q_jt.detach() + v
    opt_loss = ((opt * m) ** 2).sum() / m.sum()
    nopt = chosen.sum(dim=2).reshape(-1, 1) - q_jt.detach() + v
    nopt_loss = ((nopt.clamp(max=0) * m) ** 2).sum() / m.sum()
    loss = td_loss + lambda_opt * opt_loss + lambda_nopt * nopt_loss
    return loss, td_loss, opt_loss, nopt_loss, nopt[m.bool()]


def put_modules(key, modules):
    for prefix, module in modules:
        for name, p in module.state_dict().items():
            put(f"{key}.{prefix}.{name}", p)


def put_grads(key, modules):
    for prefix, module in modules:
        for name, p in module.named_parameters():
            put(f"{key}.grad.{prefix}.{name}", p.grad)


def check(condition, what):
    """The fixture must exercise every branch its C++ test relies on."""
    if not condition:
        sys.stderr.write(f"learner_oracle.py: the fixture does not exercise {what}\n")
        sys.exit(3)


def weighted_qmix_cases():
    """OW-QMIX and CW-QMIX (QMIX with PyMARL2 hypernetworks embed 6 / 5; central agent 6 wide,
    central mixer 7 wide), with loss coefficients other than 1 so that each term's weight is
    checked. CW's batch takes the online QMIX agents' greedy joint action at the last valid step
    of each episode, so that the u = u-hat branch of its weights is exercised."""
    for key, optimistic, alpha, qmix_coef, central_coef in (("ow_qmix", True, 0.3, 0.7, 1.3),
                                                            ("cw_qmix", False, 0.2, 1.2, 0.8)):
        agent, mixer = RnnAgent(H), QMixer(6, 2, 5)
        central_agent, central_mixer = RnnAgent(6), CentralFF(7)
        target_central_agent = perturbed_copy(central_agent)
        target_central_mixer = perturbed_copy(central_mixer)
        acts = actions.clone()
        if not optimistic:
            with torch.no_grad():
                q, _ = rnn_unroll(agent, acts)
                q[avail == 0] = -9999999
                greedy = q.max(dim=3)[1]
            for b in range(B):
                acts[b, lengths[b] - 1] = greedy[b, lengths[b] - 1]
        nets = (agent, mixer, central_agent, central_mixer, target_central_agent,
                target_central_mixer)
        loss, qmix_loss, central_loss, ws, is_max, larger, td = max_q_loss(
            nets, optimistic, alpha, qmix_coef, central_coef, acts)
        check((ws == 1).any() and (ws == alpha).any(), f"{key}: both weights")
        if optimistic:
            check((td < 0).any() and (td > 0).any(), f"{key}: both signs of the TD error")
        else:
            check((is_max & ~larger).any(), f"{key}: a greedy joint action with y below Q-hat*")
            check((larger & ~is_max).any(), f"{key}: a target above Q-hat*(u-hat)")
        online = (("agent", agent), ("mixer", mixer), ("central_agent", central_agent),
                  ("central_mixer", central_mixer))
        put_modules(key, online + (("target.central_agent", target_central_agent),
                                   ("target.central_mixer", target_central_mixer)))
        put(f"{key}.batch.actions", acts.double().reshape(-1, N))
        loss.backward()
        put(f"{key}.loss", loss)
        put(f"{key}.qmix_loss", qmix_loss)
        put(f"{key}.central_loss", central_loss)
        put(f"{key}.weight_mean", ws.mean())
        put_grads(key, online)


def qtran_cases():
    """QTRAN-base with double Q (small network, embed 6) and without (big network), lambdas other
    than PyMARL's 1 and 0.1 so that each term's weight is checked."""
    for key, double_q, big, lambda_opt, lambda_nopt in (("qtran", True, False, 0.8, 0.3),
                                                        ("qtran_single_q", False, True, 1.0, 0.1)):
        agent, mixer = RnnAgent(H), QtranBase(6, H, big)
        # V's last bias moves the L_nopt gap to a median of zero (halfway between the two middle
        # values, so that none sits on the clamp's kink), so that both of its branches count.
        with torch.no_grad():
            gap = qtran_loss((agent, mixer, agent, mixer), double_q, 1.0, 1.0)[-1].sort()[0]
            mixer.V[-1].bias -= 0.5 * (gap[(len(gap) - 1) // 2] + gap[len(gap) // 2])
        target_agent, target_mixer = perturbed_copy(agent), perturbed_copy(mixer)
        loss, td_loss, opt_loss, nopt_loss, nopt = qtran_loss(
            (agent, mixer, target_agent, target_mixer), double_q, lambda_opt, lambda_nopt)
        check((nopt < 0).any() and (nopt > 0).any(), f"{key}: both signs of the L_nopt gap")
        online = (("agent", agent), ("mixer", mixer))
        put_modules(key, online + (("target.agent", target_agent), ("target.mixer", target_mixer)))
        loss.backward()
        put(f"{key}.loss", loss)
        put(f"{key}.td_loss", td_loss)
        put(f"{key}.opt_loss", opt_loss)
        put(f"{key}.nopt_loss", nopt_loss)
        put_grads(key, online)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    # Agent forwards, both advice paths and both modes.
    for path in ("head", "recurrent"):
        agent = CadpAgent(path)
        for name, p in agent.state_dict().items():
            put(f"agent_{path}.{name}", p)
        q_c, conf = unroll(agent)
        q_d, _ = unroll(agent, decentralized=True)
        put(f"agent_{path}.q_centralized", q_c.reshape(-1, A))
        put(f"agent_{path}.q_decentralized", q_d.reshape(-1, A))
        put(f"agent_{path}.confidence", conf.reshape(-1, N))

    # Learner losses and gradients.
    # (agent, mixer, normalization, td_lambda, double_q); the target networks are perturbed
    # copies of the online ones.
    setups = {
        "qmix": (CadpAgent("head"), QMixer(6, 1, 5), "mean_entries", 0.0, True),
        "qmix2": (CadpAgent("recurrent"), QMixer(6, 2, 5), "sum_agents", 0.0, True),
        "qplex": (CadpAgent("head"), QplexMixer(6, 2, 5, 2, 0.001), "mean_entries", 0.0, True),
        "qmix_lambda": (CadpAgent("head"), QMixer(6, 1, 5), "mean_entries", 0.6, True),
        "qmix_single_q": (CadpAgent("head"), QMixer(6, 1, 5), "mean_entries", 0.0, False),
        "qplex_general": (CadpAgent("recurrent"), QplexGeneralMixer(5, 3, 3, 4), "mean_entries",
                          0.0, True),
    }
    for key, (agent, mixer, normalization, td_lambda, double_q) in setups.items():
        target_agent, target_mixer = perturbed_copy(agent), perturbed_copy(mixer)
        for prefix, module in (("agent", agent), ("mixer", mixer),
                               ("target.agent", target_agent), ("target.mixer", target_mixer)):
            for name, p in module.state_dict().items():
                put(f"{key}.{prefix}.{name}", p)
        loss, td_loss, pruning = learner_loss(agent, mixer, target_agent, target_mixer,
                                              normalization, td_lambda, double_q)
        loss.backward()
        put(f"{key}.loss", loss)
        put(f"{key}.td_loss", td_loss)
        put(f"{key}.pruning_loss", pruning)
        for prefix, module in (("agent", agent), ("mixer", mixer)):
            for name, p in module.named_parameters():
                put(f"{key}.grad.{prefix}.{name}", p.grad)

    weighted_qmix_cases()
    qtran_cases()

    fixture.write(args.out)


if __name__ == "__main__":
    main()
