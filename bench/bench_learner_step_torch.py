#!/usr/bin/python3
"""The PyTorch side of bench_learner_step: one CADP-QMIX learner step at 5m_vs_6m sizes.

Plain PyTorch as the CADP authors' PyMARL code runs it: nn.Linear / nn.GRUCell modules, the agent
called once per time step over the batch (71 slots), the target agent likewise under no_grad,
double-Q targets, QMIX mixer (single-layer hypernetworks), TD loss + alpha * pruning loss,
backward, clip_grad_norm_(10), torch.optim.Adam(lr 5e-4). float32, torch.set_num_threads(1).

Prints `torch_ms=X`: the median process CPU time of the timed steps after one warm-up step (wall
times beside it).
Usage: bench_learner_step_torch.py [repeats (default 3)]
"""
import copy
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)
torch.manual_seed(1)

N, A, O, S, B, T = 5, 12, 55, 98, 32, 70
H, K, E, EMBED = 64, 4, 32, 32
D = O + A + N


class Agent(nn.Module):
    def __init__(self):
        super().__init__()
        self.fc1 = nn.Linear(D, H)
        self.rnn = nn.GRUCell(H, H)
        self.toqueries = nn.Linear(D, K * E, bias=False)
        self.tokeys = nn.Linear(D, K * E, bias=False)
        self.tovalues = nn.Linear(D, K * E, bias=False)
        self.fc2 = nn.Linear(K * E, H)
        self.fc_inter = nn.Linear(2 * H, H)
        self.fc_last0 = nn.Linear(H, H)
        self.fc_last2 = nn.Linear(H, A)

    def forward(self, x, h):  # x [b, n, d]
        b, n, _ = x.shape
        e = F.relu(self.fc1(x.reshape(b * n, D)))
        h = self.rnn(e, h)
        split = lambda y: y.view(b, n, K, E).transpose(1, 2)
        q = split(self.toqueries(x)) / E ** 0.25
        k = split(self.tokeys(x)) / E ** 0.25
        v = split(self.tovalues(x))
        c = torch.softmax(q @ k.transpose(2, 3), dim=-1)
        z = (c @ v).transpose(1, 2).reshape(b * n, K * E)
        m = F.relu(self.fc2(z))
        u = F.relu(self.fc_inter(torch.cat([h, m], dim=-1)))
        return self.fc_last2(F.relu(self.fc_last0(u))).view(b, n, A), h, c


class QMixer(nn.Module):
    def __init__(self):
        super().__init__()
        self.hyper_w_1 = nn.Linear(S, EMBED * N)
        self.hyper_w_final = nn.Linear(S, EMBED)
        self.hyper_b_1 = nn.Linear(S, EMBED)
        self.V = nn.Sequential(nn.Linear(S, EMBED), nn.ReLU(), nn.Linear(EMBED, 1))

    def forward(self, qs, states):
        bs = qs.shape[0]
        s = states.reshape(-1, S)
        w1 = torch.abs(self.hyper_w_1(s)).view(-1, N, EMBED)
        hidden = F.elu(torch.bmm(qs.reshape(-1, 1, N), w1) + self.hyper_b_1(s).view(-1, 1, EMBED))
        w_final = torch.abs(self.hyper_w_final(s)).view(-1, EMBED, 1)
        return (torch.bmm(hidden, w_final) + self.V(s).view(-1, 1, 1)).view(bs, -1, 1)


agent, mixer = Agent(), QMixer()
target_agent, target_mixer = copy.deepcopy(agent), copy.deepcopy(mixer)
params = list(agent.parameters()) + list(mixer.parameters())
optimizer = torch.optim.Adam(params, lr=5e-4)

obs = torch.rand(B, T + 1, N, O) * 2 - 1
state = torch.rand(B, T + 1, S) * 2 - 1
avail = (torch.rand(B, T + 1, N, A) < 0.8).float()
avail[..., 0] = 1
actions = torch.zeros(B, T, N, dtype=torch.long)
reward = torch.rand(B, T)
terminated = torch.zeros(B, T)
terminated[:, -1] = 1
mask = torch.ones(B, T)
last = torch.zeros(B, T + 1, N, A)
last[:, 1:] = F.one_hot(actions, A).float()
x = torch.cat([obs, last, torch.eye(N).expand(B, T + 1, N, N)], dim=-1)


def unroll(net):
    h = torch.zeros(B * N, H)
    qs, cs = [], []
    for t in range(T + 1):
        q, h, c = net(x[:, t], h)
        qs.append(q)
        cs.append(c)
    return torch.stack(qs, dim=1), torch.stack(cs, dim=1)


def step():
    mac_out, conf = unroll(agent)
    with torch.no_grad():
        target_out, _ = unroll(target_agent)
    chosen = torch.gather(mac_out[:, :-1], 3, actions.unsqueeze(3)).squeeze(3)
    detached = mac_out.clone().detach()
    detached[avail == 0] = -9999999
    cur_max = detached[:, 1:].max(dim=3, keepdim=True)[1]
    target_out = target_out[:, 1:]
    target_out[avail[:, 1:] == 0] = -9999999
    target_q = torch.gather(target_out, 3, cur_max).squeeze(3)
    q_tot = mixer(chosen, state[:, :-1])
    with torch.no_grad():
        target_tot = target_mixer(target_q, state[:, 1:])
    y = reward.unsqueeze(2) + 0.99 * (1 - terminated.unsqueeze(2)) * target_tot
    td = (q_tot - y.detach()) * mask.unsqueeze(2)
    td_loss = (td ** 2).sum() / mask.sum()
    diag = torch.diagonal(conf[:, :-1], dim1=3, dim2=4)
    pruning = ((-torch.log(diag + 1e-8).sum(dim=(2, 3)) / (K * N * N)) * mask).sum() / mask.sum()
    loss = td_loss + 0.5 * pruning
    optimizer.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(params, 10.0)
    optimizer.step()
    return loss.item()


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    step()
    wall, cpu = [], []
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        step()
        wall.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.process_time() - cpu_start) * 1e3)
    wall.sort()
    cpu.sort()
    print(f"torch: wall median {wall[len(wall) // 2]:.1f} ms (min {wall[0]:.1f}), process CPU "
          f"median {cpu[len(cpu) // 2]:.1f} ms over {repeats} steps (torch {torch.__version__}, "
          f"1 thread)")
    print(f"torch_ms={cpu[len(cpu) // 2]:.2f}")


if __name__ == "__main__":
    main()
