#!/usr/bin/env python3
"""PyTorch reference values for Stable-Baselines3's A2C update (issue 32, item 6): three
consecutive A2C updates with SB3's optimiser and activations, in float64 and float32.

Categorical policy MLP 4-16-8-3 and a separate value MLP 4-16-8-1 with tanh hidden layers,
PyTorch default nn.Linear init (torch.manual_seed(0) for the policy, 1 for the value net; the
float64 run starts from the same values). Each update has its own batch of 10 (obs, action,
return). As SB3's A2C.train: values = V(obs); advantages = returns - values (detached);
policy_loss = -mean(advantages * log pi(a|s)); entropy_loss = -mean(H); value_loss =
mse(returns, values); loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss;
backward; clip_grad_norm_(all parameters, max_grad_norm); one torch.optim.RMSprop step
(alpha 0.99, eps 1e-5, no momentum, not centred: SB3's A2C optimizer) over policy and value
parameters together. Parameter layout: policy then value net, per layer W[out][in] row-major
then b[out].
Usage: gen_a2c_sb3_fixture.py OUTFILE
"""
import json
import platform
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)
ENT, VF, MAX_NORM, LR, ALPHA, EPS = 0.01, 0.5, 0.5, 7e-4, 0.99, 1e-5
POLICY, VALUE = [4, 16, 8, 3], [4, 16, 8, 1]


def mlp(sizes, seed):
    torch.manual_seed(seed)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def flat(net, grad=False):
    out = []
    for m in net:
        if isinstance(m, nn.Linear):
            w = m.weight.grad if grad else m.weight
            b = m.bias.grad if grad else m.bias
            out += w.detach().double().flatten().tolist() + b.detach().double().flatten().tolist()
    return out


def run(dtype):
    pi, vf = mlp(POLICY, 0).to(dtype), mlp(VALUE, 1).to(dtype)
    params = list(pi.parameters()) + list(vf.parameters())
    opt = torch.optim.RMSprop(params, lr=LR, alpha=ALPHA, eps=EPS, weight_decay=0)
    rng = np.random.default_rng(32)
    updates = []
    for _ in range(3):
        f = lambda x: torch.tensor(x.astype(np.float32).astype(np.float64), dtype=dtype)  # noqa: E731
        obs = f(rng.uniform(-2, 2, size=(10, 4)))
        actions = torch.tensor(rng.integers(0, 3, size=10))
        returns = f(rng.uniform(-1, 3, size=10))
        before = flat(pi) + flat(vf)
        values = vf(obs).flatten()
        dist = torch.distributions.Categorical(logits=pi(obs))
        logp = dist.log_prob(actions)
        adv = (returns - values).detach()
        policy_loss = -(adv * logp).mean()
        entropy = dist.entropy().mean()
        value_loss = F.mse_loss(returns, values)
        loss = policy_loss - ENT * entropy + VF * value_loss
        opt.zero_grad()
        loss.backward()
        grads = flat(pi, True) + flat(vf, True)
        norm = torch.nn.utils.clip_grad_norm_(params, MAX_NORM)
        opt.step()
        updates.append({
            "params_before": before, "obs": obs.double().tolist(), "actions": actions.tolist(),
            "returns": returns.double().tolist(),
            "policy_loss": float(policy_loss - ENT * entropy), "entropy": float(entropy),
            "value_loss": float(value_loss), "grad": grads, "grad_norm": float(norm),
            "params_after": flat(pi) + flat(vf)})
    return updates


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/a2c_sb3_update_torch.json"
    doc = {
        "header": {"description": __doc__.split("Usage:")[0].strip(),
                   "generator": "scripts/gen_a2c_sb3_fixture.py",
                   "versions": {"torch": torch.__version__, "numpy": np.__version__,
                                "python": platform.python_version()},
                   "ent_coef": ENT, "vf_coef": VF, "max_grad_norm": MAX_NORM, "lr": LR,
                   "optimizer": "rmsprop", "rms_alpha": ALPHA, "rms_eps": EPS,
                   "activation": "tanh", "policy_sizes": POLICY, "value_sizes": VALUE},
        "float64": run(torch.float64), "float32": run(torch.float32)}
    with open(path, "w") as fh:
        json.dump(doc, fh, separators=(",", ":"))
        fh.write("\n")


if __name__ == "__main__":
    main()
