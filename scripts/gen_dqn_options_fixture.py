#!/usr/bin/env python3
"""Reference values for DQN's options (issue 32, item 5), each a case of three consecutive
PyTorch updates on fixed batches, in float32 and float64 (the float64 run starts from the same
initial parameters cast to float64):

  huber       - SmoothL1 (Huber, delta 1) loss on the TD error, Double-DQN targets, 4-16-8-2;
                rewards of scale 3 so that many |TD| > 1 and the linear part is exercised.
  dueling     - a dueling head: the last layer outputs [V, A_1..A_n] (row 0 is V; the same maths
                as separate linear V and A heads on the trunk), Q = V + A - mean(A); MSE, 4-16-8-3.
  linear_lr   - dueling + Huber + plain-DQN targets (max of the target net) + a linear
                learning-rate schedule: lr_k = lr * (1 - step_k / total) (SB3's
                get_linear_fn(lr, 0, 1) at progress 1 - step/total), set on Adam's param group
                before each step; 4-32-3.
  per_huber   - Huber with importance weights: loss = mean(w * huber(q - y)), 4-16-8-2.
  n_step      - 3-step returns: each sample holds k = 1..3 rewards (k < 3 only at an episode's
                end), r = sum_i gamma^i r_i, and the target bootstraps with gamma^k:
                y = r + gamma^k (1 - d) Q_tgt(s', a*); Double DQN, MSE, 4-16-8-2.

All losses are means over the batch. Adam: torch.optim.Adam (betas .9/.999, eps 1e-8). After each
step: soft target update tgt <- tgt + tau (online - tgt). Parameter layout: l<i>.weight
W[out][in], l<i>.bias b[out], PyTorch's default nn.Linear init with torch.manual_seed(seed)
(online) and torch.manual_seed(seed + 1) (target).
Usage: gen_dqn_options_fixture.py OUTFILE
"""
import json
import platform
import sys

import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)

CASES = [
    dict(name="huber", sizes=[4, 16, 8, 2], loss="huber", dueling=False, double=True,
         lr=1e-3, gamma=0.99, tau=0.005, reward_scale=3.0, weights=False, schedule=None, seed=10),
    dict(name="dueling", sizes=[4, 16, 8, 3], loss="mse", dueling=True, double=True,
         lr=1e-3, gamma=0.99, tau=0.005, reward_scale=1.0, weights=False, schedule=None, seed=20),
    dict(name="linear_lr", sizes=[4, 32, 3], loss="huber", dueling=True, double=False,
         lr=5e-3, gamma=0.9, tau=0.01, reward_scale=2.0, weights=False,
         schedule=dict(total=1000, steps=[100, 400, 900]), seed=30),
    dict(name="per_huber", sizes=[4, 16, 8, 2], loss="huber", dueling=False, double=True,
         lr=1e-3, gamma=0.99, tau=0.005, reward_scale=3.0, weights=True, schedule=None, seed=40),
    dict(name="n_step", sizes=[4, 16, 8, 2], loss="mse", dueling=False, double=True,
         lr=1e-3, gamma=0.95, tau=0.005, reward_scale=1.0, weights=False, schedule=None, seed=50,
         n_step=3),
]


class QNet(nn.Module):
    """An MLP; with `dueling`, its last layer is [V; A] and forward returns V + A - mean(A)."""

    def __init__(self, sizes, dueling, seed):
        super().__init__()
        torch.manual_seed(seed)
        outs = sizes[1:-1] + [sizes[-1] + (1 if dueling else 0)]
        ins = sizes[:-1]
        self.layers = nn.ModuleList(nn.Linear(i, o) for i, o in zip(ins, outs))
        self.dueling = dueling

    def forward(self, x):
        for k, lin in enumerate(self.layers):
            x = lin(x)
            if k + 1 < len(self.layers):
                x = torch.relu(x)
        if self.dueling:
            v, a = x[:, :1], x[:, 1:]
            x = v + a - a.mean(dim=1, keepdim=True)
        return x


def state(net, grad=False):
    out = {}
    for i, lin in enumerate(net.layers):
        w, b = (lin.weight.grad, lin.bias.grad) if grad else (lin.weight, lin.bias)
        out[f"l{i}.weight"] = w.detach().double().tolist()
        out[f"l{i}.bias"] = b.detach().double().tolist()
    return out


def make_batches(case, rng):
    dim, na = case["sizes"][0], case["sizes"][-1]
    out = []
    for _ in range(3):
        s = rng.uniform(-2.0, 2.0, size=(32, dim))
        s2 = s + rng.normal(0, 0.1, size=(32, dim))
        a = rng.integers(0, na, 32)
        term = (rng.random(32) < 0.15).astype(np.int64)
        r = rng.normal(0, case["reward_scale"], 32)
        w = rng.uniform(0.2, 1.0, 32) if case["weights"] else None
        f = lambda x: x.astype(np.float32).astype(np.float64)  # noqa: E731
        b = dict(s=f(s), a=a, r=f(r), term=term, s2=f(s2), w=None if w is None else f(w))
        n = case.get("n_step")
        if n:
            # k rewards each: n mostly, fewer where the episode ended after them.
            k = np.where(rng.random(32) < 0.3, rng.integers(1, n, 32), n)
            seqs = [f(rng.normal(0, case["reward_scale"], int(j))) for j in k]
            b["k"] = k
            b["rewards"] = seqs
            b["r"] = np.array([sum(case["gamma"] ** i * x for i, x in enumerate(q)) for q in seqs])
        out.append(b)
    return out


def run(case, dtype, batches):
    net = QNet(case["sizes"], case["dueling"], case["seed"])
    tgt = QNet(case["sizes"], case["dueling"], case["seed"] + 1)
    init_online, init_tgt = state(net), state(tgt)
    net, tgt = net.to(dtype), tgt.to(dtype)
    opt = torch.optim.Adam(net.parameters(), lr=case["lr"], betas=(0.9, 0.999), eps=1e-8)
    steps = []
    for k, b in enumerate(batches):
        lr = case["lr"]
        if case["schedule"]:
            lr = case["lr"] * (1.0 - case["schedule"]["steps"][k] / case["schedule"]["total"])
            for g in opt.param_groups:
                g["lr"] = lr
        t = lambda x: torch.tensor(x, dtype=dtype)  # noqa: E731
        s, s2, r, d = t(b["s"]), t(b["s2"]), t(b["r"]), t(b["term"])
        a = torch.tensor(b["a"])
        with torch.no_grad():
            q_s2_online = net(s2)
            q_s2_tgt = tgt(s2)
            pick = q_s2_online if case["double"] else q_s2_tgt
            a_star = pick.argmax(dim=1, keepdim=True)
            disc = case["gamma"] ** t(b["k"]) if "k" in b else case["gamma"]
            y = r + disc * (1.0 - d) * q_s2_tgt.gather(1, a_star).squeeze(1)
        q_all = net(s)
        q = q_all.gather(1, a.unsqueeze(1)).squeeze(1)
        if case["loss"] == "huber":
            per = nn.functional.smooth_l1_loss(q, y, reduction="none", beta=1.0)
        else:
            per = (q - y) ** 2
        loss = (per * t(b["w"])).mean() if b["w"] is not None else per.mean()
        opt.zero_grad()
        loss.backward()
        g = state(net, grad=True)
        opt.step()
        with torch.no_grad():
            for pt, po in zip(tgt.parameters(), net.parameters()):
                pt.lerp_(po, case["tau"])
        steps.append(dict(
            lr=lr, q_s=q_all.detach().double().tolist(), a_star=a_star.squeeze(1).tolist(),
            td_target=y.double().tolist(), q_taken=q.detach().double().tolist(),
            huber_linear=int(((q - y).abs() > 1.0).sum()), loss=float(loss.item()), grads=g,
            online_after_adam=state(net), target_after_soft_update=state(tgt)))
    return init_online, init_tgt, steps


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/dqn_options_torch.json"
    rng = np.random.default_rng(2032)
    cases = []
    for case in CASES:
        batches = make_batches(case, rng)
        io32, it32, st32 = run(case, torch.float32, batches)
        io64, it64, st64 = run(case, torch.float64, batches)
        assert io32 == io64 and it32 == it64
        cases.append(dict(
            config={k: v for k, v in case.items() if k not in ("seed", "reward_scale")},
            initial_online=io32, initial_target=it32,
            batches=[dict(s=b["s"].tolist(), a=b["a"].tolist(), r=b["r"].tolist(),
                          terminated=b["term"].tolist(), s2=b["s2"].tolist(),
                          w=None if b["w"] is None else b["w"].tolist(),
                          **({"k": b["k"].tolist(), "rewards": [q.tolist() for q in b["rewards"]]}
                             if "k" in b else {})) for b in batches],
            float32_updates=st32, float64_updates=st64))
        print(case["name"], [u["loss"] for u in st64], "huber linear:",
              [u["huber_linear"] for u in st64], file=sys.stderr)
    doc = dict(
        header=dict(description=__doc__.split("Usage:")[0].strip(),
                    adam=dict(betas=[0.9, 0.999], eps=1e-8),
                    versions=dict(torch=torch.__version__, numpy=np.__version__,
                                  python=platform.python_version()),
                    generator="scripts/gen_dqn_options_fixture.py"),
        cases=cases)
    with open(path, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")


if __name__ == "__main__":
    main()
