#!/usr/bin/python3
"""PyTorch oracle for core/nn: writes fixed inputs, weights, outputs and gradients as text.

Run at test time by CTest (fixture nn_oracle_fixtures) with Debian's python3-torch; nothing it
writes is committed. Every tensor is float64 and printed with 17 significant digits, so the C++
double path can be compared to 1e-9 relative.

Format, one tensor per record:
    tensor <name> <rows> <cols>
    <rows*cols values, row-major, space-separated>

Usage: nn_oracle.py --out FILE
"""
import argparse
import math
import sys

from fixture_writer import FixtureWriter

try:
    import torch
except ImportError as e:  # Fail loudly: the oracle tests must not pass without the oracle.
    sys.stderr.write(f"nn_oracle.py: PyTorch is not importable ({e}); install python3-torch\n")
    sys.exit(2)

torch.set_default_dtype(torch.float64)
torch.manual_seed(1234)

fixture = FixtureWriter()
put = fixture.put


def randn(*shape):
    return torch.randn(*shape)


def weighted_sum(out, name):
    """sum(out * w) for a fixed random weight w, so every output gets a distinct gradient."""
    w = torch.rand(out.shape) + 0.5
    put(name, w.reshape(out.shape[0], -1))
    return (out * w).sum()


def linear_case():
    fc = torch.nn.Linear(7, 4)
    x = randn(5, 7).requires_grad_()
    put("linear.x", x)
    put("linear.weight", fc.weight)
    put("linear.bias", fc.bias)
    y = fc(x)
    put("linear.y", y)
    weighted_sum(y, "linear.r").backward()
    put("linear.dx", x.grad)
    put("linear.dweight", fc.weight.grad)
    put("linear.dbias", fc.bias.grad)


def gru_case():
    steps, rows, inp, hidden = 10, 3, 6, 5
    cell = torch.nn.GRUCell(inp, hidden)
    x = randn(steps * rows, inp).requires_grad_()
    h0 = randn(rows, hidden).requires_grad_()
    for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
        put(f"gru.{name}", getattr(cell, name))
    put("gru.x", x)
    put("gru.h0", h0)
    h = h0
    outs = []
    for t in range(steps):
        h = cell(x[t * rows:(t + 1) * rows], h)
        outs.append(h)
    hs = torch.cat(outs, 0)
    put("gru.hs", hs)
    weighted_sum(hs, "gru.r").backward()
    put("gru.dx", x.grad)
    put("gru.dh0", h0.grad)
    for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
        put(f"gru.d{name}", getattr(cell, name).grad)


def attention_case():
    # The CADP agent's self-attention: bias-free q/k/v projections of the agent input, logits
    # scaled by 1/sqrt(E) (q and k each by E**-0.25), softmax over all agents of one group.
    groups, n, inp, heads, e = 4, 5, 9, 4, 8
    toq = torch.nn.Linear(inp, heads * e, bias=False)
    tok = torch.nn.Linear(inp, heads * e, bias=False)
    tov = torch.nn.Linear(inp, heads * e, bias=False)
    x = randn(groups * n, inp).requires_grad_()
    put("att.x", x)
    put("att.toqueries.weight", toq.weight)
    put("att.tokeys.weight", tok.weight)
    put("att.tovalues.weight", tov.weight)
    xb = x.reshape(groups, n, inp)
    q = toq(xb).reshape(groups, n, heads, e).transpose(1, 2) / e ** 0.25
    k = tok(xb).reshape(groups, n, heads, e).transpose(1, 2) / e ** 0.25
    v = tov(xb).reshape(groups, n, heads, e).transpose(1, 2)
    c = torch.softmax(q @ k.transpose(-1, -2), dim=-1)  # [groups, heads, n, n]
    z = (c @ v).transpose(1, 2).reshape(groups * n, heads * e)
    conf = c.reshape(groups * heads * n, n)
    put("att.z", z)
    put("att.confidence", conf)
    loss = weighted_sum(z, "att.rz") + weighted_sum(conf, "att.rc")
    loss.backward()
    put("att.dx", x.grad)
    put("att.dtoqueries.weight", toq.weight.grad)
    put("att.dtokeys.weight", tok.weight.grad)
    put("att.dtovalues.weight", tov.weight.grad)


def layernorm_case():
    ln = torch.nn.LayerNorm(6)
    with torch.no_grad():
        ln.weight.copy_(randn(6))
        ln.bias.copy_(randn(6))
    x = (randn(4, 6) * 3).requires_grad_()
    put("ln.x", x)
    put("ln.weight", ln.weight)
    put("ln.bias", ln.bias)
    y = ln(x)
    put("ln.y", y)
    weighted_sum(y, "ln.r").backward()
    put("ln.dx", x.grad)
    put("ln.dweight", ln.weight.grad)
    put("ln.dbias", ln.bias.grad)


def optimizer_case(name, make):
    p = torch.nn.Parameter(randn(3, 4))
    put(f"{name}.p0", p)
    opt = make([p])
    for step in range(3):
        g = randn(3, 4)
        put(f"{name}.g{step}", g)
        p.grad = g.clone()
        opt.step()
    put(f"{name}.p3", p)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    linear_case()
    gru_case()
    attention_case()
    layernorm_case()
    optimizer_case("adam", lambda ps: torch.optim.Adam(ps, lr=0.01, betas=(0.9, 0.999),
                                                       eps=1e-8))
    optimizer_case("rmsprop", lambda ps: torch.optim.RMSprop(ps, lr=0.01, alpha=0.99, eps=1e-5))
    fixture.write(args.out)


if __name__ == "__main__":
    main()
