#!/usr/bin/env python3
"""PyTorch reference values for one A2C update and one DDPG update (maces issue 12).

A2C (`a2c_update_torch.json`): categorical policy MLP 4-16-8-3 and a separate value MLP
4-16-8-1, ReLU hidden layers, PyTorch default nn.Linear init (torch.manual_seed(0) for the
policy, 1 for the value net). One batch of 10 (obs, action, return). As Stable-Baselines3's
A2C.train: values = V(obs); advantages = returns - values (detached); policy_loss =
-mean(advantages * log pi(a|s)); entropy_loss = -mean(H); value_loss = mse(returns, values);
loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss; backward;
clip_grad_norm_(all parameters, max_grad_norm); one Adam step (lr 7e-4, betas .9/.999, eps
1e-8) over policy and value parameters together.

DDPG (`ddpg_update_torch.json`): actor MLP 3-16-12-1 with tanh output (seed 2), critic MLP
(3+1)-16-12-1 on concat(obs, action) (seed 3); targets start as copies. One batch of 12
(obs, action in [-1, 1], reward, done, next_obs). As SB3's TD3.train with one critic and no
target smoothing (SB3's DDPG): y = r + (1 - done) * gamma * Q_t(s', mu_t(s')); critic_loss =
mse(Q(s, a), y); critic Adam step; actor_loss = -mean(Q(s, mu(s))) with the updated critic;
actor Adam step; polyak update of both targets: t = t * (1 - tau) + tau * p.

Everything is computed in float64 (initial parameters cast from the float32 init) and in
float32. Parameter layout per network: for each layer W[out][in] row-major then b[out].
Usage: gen_pg_ddpg_fixtures.py OUTDIR
"""
import json
import platform
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)


def mlp(sizes, seed, tanh=False):
    torch.manual_seed(seed)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(nn.ReLU())
    if tanh:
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


def a2c(dtype):
    pi = mlp([4, 16, 8, 3], 0).to(dtype)
    vf = mlp([4, 16, 8, 1], 1).to(dtype)
    rng = np.random.default_rng(7)
    obs = torch.tensor(rng.uniform(-2, 2, size=(10, 4)), dtype=dtype)
    actions = torch.tensor(rng.integers(0, 3, size=10))
    returns = torch.tensor(rng.uniform(-1, 3, size=10), dtype=dtype)
    ent_coef, vf_coef, max_norm, lr = 0.01, 0.5, 0.5, 7e-4
    before = flat(pi) + flat(vf)
    opt = torch.optim.Adam(list(pi.parameters()) + list(vf.parameters()), lr=lr)
    values = vf(obs).flatten()
    dist = torch.distributions.Categorical(logits=pi(obs))
    logp = dist.log_prob(actions)
    adv = (returns - values).detach()
    policy_loss = -(adv * logp).mean()
    entropy = dist.entropy().mean()
    value_loss = F.mse_loss(returns, values)
    loss = policy_loss - ent_coef * entropy + vf_coef * value_loss
    opt.zero_grad()
    loss.backward()
    grads = flat(pi, True) + flat(vf, True)
    norm = torch.nn.utils.clip_grad_norm_(list(pi.parameters()) + list(vf.parameters()), max_norm)
    opt.step()
    return {
        "params_before": before,
        "obs": obs.double().tolist(),
        "actions": actions.tolist(),
        "returns": returns.double().tolist(),
        "policy_loss": float(policy_loss - ent_coef * entropy),
        "entropy": float(entropy),
        "value_loss": float(value_loss),
        "grad": grads,
        "grad_norm": float(norm),
        "params_after": flat(pi) + flat(vf),
    }


def ddpg(dtype):
    actor = mlp([3, 16, 12, 1], 2, tanh=True).to(dtype)
    critic = mlp([4, 16, 12, 1], 3).to(dtype)
    actor_t = mlp([3, 16, 12, 1], 2, tanh=True).to(dtype)
    critic_t = mlp([4, 16, 12, 1], 3).to(dtype)
    actor_t.load_state_dict(actor.state_dict())
    critic_t.load_state_dict(critic.state_dict())
    gamma, tau, lr = 0.99, 0.005, 1e-3
    rng = np.random.default_rng(11)
    n = 12
    obs = torch.tensor(rng.uniform(-1, 1, size=(n, 3)) * [1, 1, 8], dtype=dtype)
    act = torch.tensor(rng.uniform(-1, 1, size=(n, 1)), dtype=dtype)
    rew = torch.tensor(rng.uniform(-16, 0, size=(n, 1)), dtype=dtype)
    done = torch.tensor((rng.uniform(size=(n, 1)) < 0.25).astype(float), dtype=dtype)
    obs2 = torch.tensor(rng.uniform(-1, 1, size=(n, 3)) * [1, 1, 8], dtype=dtype)
    before = {"actor": flat(actor), "critic": flat(critic)}
    a_opt = torch.optim.Adam(actor.parameters(), lr=lr)
    c_opt = torch.optim.Adam(critic.parameters(), lr=lr)
    with torch.no_grad():
        q_next = critic_t(torch.cat([obs2, actor_t(obs2)], dim=1))
        y = rew + (1 - done) * gamma * q_next
    q = critic(torch.cat([obs, act], dim=1))
    critic_loss = F.mse_loss(q, y)
    c_opt.zero_grad()
    critic_loss.backward()
    critic_grad = flat(critic, True)
    c_opt.step()
    actor_loss = -critic(torch.cat([obs, actor(obs)], dim=1)).mean()
    a_opt.zero_grad()
    actor_loss.backward()
    actor_grad = flat(actor, True)
    a_opt.step()
    with torch.no_grad():
        for t, p in zip(list(critic_t.parameters()), list(critic.parameters())):
            t.mul_(1 - tau)
            torch.add(t, p, alpha=tau, out=t)
        for t, p in zip(list(actor_t.parameters()), list(actor.parameters())):
            t.mul_(1 - tau)
            torch.add(t, p, alpha=tau, out=t)
    return {
        "params_before": before,
        "obs": obs.double().tolist(),
        "actions": act.double().flatten().tolist(),
        "rewards": rew.double().flatten().tolist(),
        "dones": done.double().flatten().tolist(),
        "next_obs": obs2.double().tolist(),
        "critic_loss": float(critic_loss),
        "actor_loss": float(actor_loss),
        "critic_grad": critic_grad,
        "actor_grad": actor_grad,
        "params_after": {
            "actor": flat(actor),
            "critic": flat(critic),
            "actor_target": flat(actor_t),
            "critic_target": flat(critic_t),
        },
    }


def header(desc):
    return {
        "description": desc,
        "generator": "scripts/gen_pg_ddpg_fixtures.py",
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version()},
    }


def main(out):
    doc = __doc__.split("\n\n")
    a2c_doc = {"header": {**header(doc[1]), "ent_coef": 0.01, "vf_coef": 0.5, "max_grad_norm": 0.5, "lr": 7e-4,
                          "policy_sizes": [4, 16, 8, 3], "value_sizes": [4, 16, 8, 1]},
               "float64": a2c(torch.float64), "float32": a2c(torch.float32)}
    ddpg_doc = {"header": {**header(doc[2]), "gamma": 0.99, "tau": 0.005, "lr": 1e-3,
                           "actor_sizes": [3, 16, 12, 1], "critic_sizes": [4, 16, 12, 1]},
                "float64": ddpg(torch.float64), "float32": ddpg(torch.float32)}
    with open(f"{out}/a2c_update_torch.json", "w") as f:
        json.dump(a2c_doc, f)
    with open(f"{out}/ddpg_update_torch.json", "w") as f:
        json.dump(ddpg_doc, f)


if __name__ == "__main__":
    main(sys.argv[1])
