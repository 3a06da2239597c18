"""Reference PPO mini-batch updates in PyTorch, for tests/ppo_conformance.rs.

`ppo_update_torch.json`: a policy MLP 4-16-8-k and a separate value MLP 4-16-8-1 with tanh
hidden layers (PyTorch default init, seeds 0 and 1), one Adam over both (lr 3e-4, eps 1e-5,
as Stable-Baselines3's ActorCriticPolicy), a mini-batch of 10 samples with given old
log-probabilities (the current ones shifted by up to ±0.4, so some ratios leave [0.8, 1.2]),
GAE advantages, returns and old values. The loss is SB3's PPO.train: advantages normalised
(std unbiased, + 1e-8), -mean(min(r A, clip(r, 0.8, 1.2) A)), ent_coef 0.01 times
-mean(entropy), vf_coef 0.5 times mse(returns, V) or, with clip_range_vf 0.2,
mse(returns, V_old + clamp(V - V_old, -0.2, 0.2)); gradient norm clipped at 0.5, one Adam
step. Cases: a categorical head (k = 3) with the value clip, and a diagonal Gaussian head
(k = 2, state-independent log_std starting at -0.5) without it; float64 and float32.

Usage: gen_ppo_fixture.py OUTDIR
"""
import json
import platform
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)


OBS_DIM, HIDDEN = 4, [16, 8]


def mlp(sizes, seed):
    torch.manual_seed(seed)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def flat(params, grad=False):
    out = []
    for p in params:
        t = p.grad if grad else p
        out += t.detach().double().flatten().tolist()
    return out


def case(dtype, gaussian):
    k = 2 if gaussian else 3
    pi, vf = mlp([OBS_DIM, *HIDDEN, k], 0).to(dtype), mlp([OBS_DIM, *HIDDEN, 1], 1).to(dtype)
    params = list(pi.parameters()) + list(vf.parameters())
    log_std = None
    if gaussian:
        log_std = nn.Parameter(torch.full((k,), -0.5, dtype=dtype))
        params.append(log_std)
    rng = np.random.default_rng(31 if gaussian else 30)
    n = 10
    obs = torch.tensor(rng.uniform(-2, 2, size=(n, 4)), dtype=dtype)
    if gaussian:
        actions = torch.tensor(rng.normal(size=(n, k)), dtype=dtype)
    else:
        actions = torch.tensor(rng.integers(0, k, size=n))

    def dist():
        out = pi(obs)
        if gaussian:
            return torch.distributions.Normal(out, log_std.exp())
        return torch.distributions.Categorical(logits=out)

    def log_prob(d):
        lp = d.log_prob(actions)
        return lp.sum(dim=1) if gaussian else lp

    with torch.no_grad():
        cur = log_prob(dist())
        v_now = vf(obs).flatten()
    old_log_prob = cur + torch.tensor(rng.uniform(-0.4, 0.4, size=n), dtype=dtype)
    old_values = v_now + torch.tensor(rng.uniform(-0.5, 0.5, size=n), dtype=dtype)
    advantages = torch.tensor(rng.normal(size=n), dtype=dtype)
    returns = old_values + advantages
    before = flat(params)
    clip, clip_vf, ent_coef, vf_coef, max_norm = 0.2, (None if gaussian else 0.2), 0.01, 0.5, 0.5
    opt = torch.optim.Adam(params, lr=3e-4, eps=1e-5)

    d = dist()
    lp = log_prob(d)
    values = vf(obs).flatten()
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    ratio = torch.exp(lp - old_log_prob)
    policy_loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
    if clip_vf is None:
        values_pred = values
    else:
        values_pred = old_values + torch.clamp(values - old_values, -clip_vf, clip_vf)
    value_loss = F.mse_loss(returns, values_pred)
    ent = d.entropy()
    entropy = (ent.sum(dim=1) if gaussian else ent).mean()
    loss = policy_loss + ent_coef * -entropy + vf_coef * value_loss
    opt.zero_grad()
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
    grad = flat(params, True)
    opt.step()
    return {
        "head": "gaussian" if gaussian else "categorical",
        "k": k,
        "clip_range_vf": clip_vf,
        "params_before": before,
        "obs": obs.double().tolist(),
        "actions": actions.double().tolist() if gaussian else actions.tolist(),
        "old_log_prob": old_log_prob.double().tolist(),
        "advantages": advantages.double().tolist(),
        "returns": returns.double().tolist(),
        "old_values": old_values.double().tolist(),
        "policy_loss": float(policy_loss),
        "value_loss": float(value_loss),
        "entropy": float(entropy),
        "grad_norm": float(norm),
        "grad_clipped": grad,
        "params_after": flat(params),
    }


def main(out):
    doc = {
        "header": {
            "description": __doc__.split("\n\n")[1],
            "generator": "scripts/gen_ppo_fixture.py",
            "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version()},
            "clip_range": 0.2, "ent_coef": 0.01, "vf_coef": 0.5, "max_grad_norm": 0.5, "lr": 3e-4, "adam_eps": 1e-5,
            "obs_dim": OBS_DIM, "hidden": HIDDEN, "activation": "tanh",
        },
        "categorical_float64": case(torch.float64, False),
        "categorical_float32": case(torch.float32, False),
        "gaussian_float64": case(torch.float64, True),
        "gaussian_float32": case(torch.float32, True),
    }
    with open(f"{out}/ppo_update_torch.json", "w") as f:
        json.dump(doc, f)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures")
