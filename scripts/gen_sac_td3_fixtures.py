"""Reference single updates of TD3 and SAC in PyTorch, for tests/sac_td3_conformance.rs.

TD3 (`td3_update_torch.json`): actor MLP 3-16-12-1 with tanh output (seed 4), twin critics
4-16-12-1 (seeds 5 and 6), PyTorch default init, Adam lr 1e-3 (one optimiser over both
critics, as Stable-Baselines3), gamma 0.99, tau 0.005, a batch of 12 Pendulum-like
transitions with given target smoothing noise (already clipped at 0.5). Two updates with
policy delay 2, as SB3's TD3.train: the first moves only the critics, the second the critics,
then the actor, then the Polyak moves of critics and actor. Parameters after each update.

SAC (`sac_update_torch.json`): actor trunk 3-16-12 (ReLU after both) with heads mu and
log_std (seed 7; the heads stacked are one 12-2 layer), twin critics 4-16-12-1 (seeds 8 and
9), Adam lr 3e-4 for actor, critics and log alpha (starting at log 1 = 0), target entropy -1,
gamma 0.99, tau 0.005, the same batch with given standard-normal draws for the actions at s
and at s'. One update in SB3's order (SAC.train): temperature step, critic step, actor step
through the updated critics, Polyak move of the critics. A second case has a fixed alpha 0.2
and one log_std bias set to 3 so the clamp at 2 is exercised.

Both in float64 and float32. Usage: gen_sac_td3_fixtures.py OUTDIR
"""
import json
import math
import platform
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)


def mlp(sizes, seed, relu_last=False):
    torch.manual_seed(seed)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes) or relu_last:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def flat(modules, grad=False):
    out = []
    for net in modules:
        for m in net.modules():
            if isinstance(m, nn.Linear):
                w = m.weight.grad if grad else m.weight
                b = m.bias.grad if grad else m.bias
                out += w.detach().double().flatten().tolist() + b.detach().double().flatten().tolist()
    return out


def actor_flat(actor, grad=False):
    """The SAC actor in maces's layout: the trunk, then the heads as one Linear(12, 2)."""
    g = (lambda p: p.grad) if grad else (lambda p: p)
    w = torch.cat([g(actor.mu.weight), g(actor.log_std.weight)])
    b = torch.cat([g(actor.mu.bias), g(actor.log_std.bias)])
    return flat([actor.latent_pi], grad) + w.detach().double().flatten().tolist() + b.detach().double().flatten().tolist()


def polyak(target, online, tau):
    with torch.no_grad():
        for t, p in zip(list(target.parameters()), list(online.parameters())):
            t.mul_(1 - tau)
            torch.add(t, p, alpha=tau, out=t)


def batch(dtype, n=12):
    rng = np.random.default_rng(21)
    obs = rng.uniform(-1, 1, size=(n, 3)) * [1, 1, 8]
    act = rng.uniform(-1, 1, size=(n, 1))
    rew = rng.uniform(-16, 0, size=(n, 1))
    done = (rng.uniform(size=(n, 1)) < 0.25).astype(float)
    obs2 = rng.uniform(-1, 1, size=(n, 3)) * [1, 1, 8]
    t = lambda x: torch.tensor(x, dtype=dtype)
    return rng, {"obs": t(obs), "act": t(act), "rew": t(rew), "done": t(done), "obs2": t(obs2)}


def batch_json(b):
    return {
        "obs": b["obs"].double().tolist(),
        "actions": b["act"].double().flatten().tolist(),
        "rewards": b["rew"].double().flatten().tolist(),
        "dones": b["done"].double().flatten().tolist(),
        "next_obs": b["obs2"].double().tolist(),
    }


def td3(dtype):
    gamma, tau, lr, delay = 0.99, 0.005, 1e-3, 2
    actor = nn.Sequential(*mlp([3, 16, 12, 1], 4), nn.Tanh()).to(dtype)
    q1, q2 = mlp([4, 16, 12, 1], 5).to(dtype), mlp([4, 16, 12, 1], 6).to(dtype)
    actor_t = nn.Sequential(*mlp([3, 16, 12, 1], 4), nn.Tanh()).to(dtype)
    q1_t, q2_t = mlp([4, 16, 12, 1], 5).to(dtype), mlp([4, 16, 12, 1], 6).to(dtype)
    actor_t.load_state_dict(actor.state_dict())
    rng, b = batch(dtype)
    before = {"actor": flat([actor]), "critic": flat([q1, q2])}
    a_opt = torch.optim.Adam(actor.parameters(), lr=lr)
    c_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=lr)
    updates = []
    for k in range(1, 3):
        noise = torch.tensor(np.clip(rng.normal(0, 0.2, size=(12, 1)), -0.5, 0.5), dtype=dtype)
        with torch.no_grad():
            a2 = (actor_t(b["obs2"]) + noise).clamp(-1, 1)
            x2 = torch.cat([b["obs2"], a2], dim=1)
            q_next = torch.min(torch.cat([q1_t(x2), q2_t(x2)], dim=1), dim=1, keepdim=True)[0]
            y = b["rew"] + (1 - b["done"]) * gamma * q_next
        x = torch.cat([b["obs"], b["act"]], dim=1)
        critic_loss = sum(F.mse_loss(q(x), y) for q in (q1, q2))
        c_opt.zero_grad()
        critic_loss.backward()
        c_opt.step()
        out = {"noise": noise.double().flatten().tolist(), "critic_loss": float(critic_loss)}
        if k % delay == 0:
            actor_loss = -q1(torch.cat([b["obs"], actor(b["obs"])], dim=1)).mean()
            a_opt.zero_grad()
            actor_loss.backward()
            a_opt.step()
            polyak(q1_t, q1, tau)
            polyak(q2_t, q2, tau)
            polyak(actor_t, actor, tau)
            out["actor_loss"] = float(actor_loss)
        out["params_after"] = {
            "actor": flat([actor]),
            "critic": flat([q1, q2]),
            "actor_target": flat([actor_t]),
            "critic_target": flat([q1_t, q2_t]),
        }
        updates.append(out)
    return {"params_before": before, **batch_json(b), "updates": updates}


class SacActor(nn.Module):
    def __init__(self, seed):
        super().__init__()
        torch.manual_seed(seed)
        self.latent_pi = mlp([3, 16, 12], seed, relu_last=True)
        torch.manual_seed(seed + 100)
        head = nn.Linear(12, 2)
        self.mu = nn.Linear(12, 1)
        self.log_std = nn.Linear(12, 1)
        with torch.no_grad():
            self.mu.weight.copy_(head.weight[:1])
            self.mu.bias.copy_(head.bias[:1])
            self.log_std.weight.copy_(head.weight[1:])
            self.log_std.bias.copy_(head.bias[1:])

    def action_log_prob(self, obs, eps):
        h = self.latent_pi(obs)
        mean = self.mu(h)
        log_std = torch.clamp(self.log_std(h), -20, 2)
        dist = torch.distributions.Normal(mean, log_std.exp())
        u = mean + log_std.exp() * eps  # rsample with the given draw
        a = torch.tanh(u)
        logp = dist.log_prob(u).sum(dim=1) - torch.sum(torch.log(1 - a ** 2 + 1e-6), dim=1)
        return a, logp


def sac(dtype, fixed_alpha=None, log_std_bias=None):
    gamma, tau, lr, target_entropy = 0.99, 0.005, 3e-4, -1.0
    actor = SacActor(7).to(dtype)
    if log_std_bias is not None:
        with torch.no_grad():
            actor.log_std.bias.fill_(log_std_bias)
    q1, q2 = mlp([4, 16, 12, 1], 8).to(dtype), mlp([4, 16, 12, 1], 9).to(dtype)
    q1_t, q2_t = mlp([4, 16, 12, 1], 8).to(dtype), mlp([4, 16, 12, 1], 9).to(dtype)
    rng, b = batch(dtype)
    eps_pi = torch.tensor(rng.normal(size=(12, 1)), dtype=dtype)
    eps_next = torch.tensor(rng.normal(size=(12, 1)), dtype=dtype)
    before = {"actor": actor_flat(actor), "critic": flat([q1, q2])}
    log_alpha = torch.zeros(1, dtype=dtype, requires_grad=True)
    a_opt = torch.optim.Adam(actor.parameters(), lr=lr)
    c_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=lr)
    e_opt = torch.optim.Adam([log_alpha], lr=lr)

    actions_pi, log_prob = actor.action_log_prob(b["obs"], eps_pi)
    log_prob = log_prob.reshape(-1, 1)
    alpha_loss = 0.0
    if fixed_alpha is None:
        alpha = torch.exp(log_alpha.detach())
        ent_loss = -(log_alpha * (log_prob + target_entropy).detach()).mean()
        e_opt.zero_grad()
        ent_loss.backward()
        e_opt.step()
        alpha_loss = float(ent_loss)
    else:
        alpha = torch.tensor(fixed_alpha, dtype=dtype)
    with torch.no_grad():
        a2, logp2 = actor.action_log_prob(b["obs2"], eps_next)
        x2 = torch.cat([b["obs2"], a2], dim=1)
        q_next = torch.min(torch.cat([q1_t(x2), q2_t(x2)], dim=1), dim=1, keepdim=True)[0]
        q_next = q_next - alpha * logp2.reshape(-1, 1)
        y = b["rew"] + (1 - b["done"]) * gamma * q_next
    x = torch.cat([b["obs"], b["act"]], dim=1)
    critic_loss = 0.5 * sum(F.mse_loss(q(x), y) for q in (q1, q2))
    c_opt.zero_grad()
    critic_loss.backward()
    c_opt.step()
    x_pi = torch.cat([b["obs"], actions_pi], dim=1)
    min_q = torch.min(torch.cat([q1(x_pi), q2(x_pi)], dim=1), dim=1, keepdim=True)[0]
    actor_loss = (alpha * log_prob - min_q).mean()
    a_opt.zero_grad()
    actor_loss.backward()
    actor_grad = actor_flat(actor, True)
    a_opt.step()
    polyak(q1_t, q1, tau)
    polyak(q2_t, q2, tau)
    return {
        "fixed_alpha": fixed_alpha,
        "params_before": before,
        **batch_json(b),
        "eps_pi": eps_pi.double().flatten().tolist(),
        "eps_next": eps_next.double().flatten().tolist(),
        "log_prob": log_prob.detach().double().flatten().tolist(),
        "alpha": float(alpha),
        "alpha_loss": alpha_loss,
        "critic_loss": float(critic_loss),
        "actor_loss": float(actor_loss),
        "actor_grad": actor_grad,
        "params_after": {
            "actor": actor_flat(actor),
            "critic": flat([q1, q2]),
            "critic_target": flat([q1_t, q2_t]),
            "log_alpha": float(log_alpha.detach()),
        },
    }


def header(desc):
    return {
        "description": desc,
        "generator": "scripts/gen_sac_td3_fixtures.py",
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version()},
    }


def main(out):
    doc = __doc__.split("\n\n")
    td3_doc = {"header": {**header(doc[1]), "gamma": 0.99, "tau": 0.005, "lr": 1e-3, "policy_delay": 2,
                          "actor_sizes": [3, 16, 12, 1], "critic_sizes": [4, 16, 12, 1]},
               "float64": td3(torch.float64), "float32": td3(torch.float32)}
    sac_doc = {"header": {**header(doc[2]), "gamma": 0.99, "tau": 0.005, "lr": 3e-4, "target_entropy": -1.0,
                          "actor_sizes": [3, 16, 12, 2], "critic_sizes": [4, 16, 12, 1]},
               "float64": sac(torch.float64), "float32": sac(torch.float32),
               "float64_fixed_clamped": sac(torch.float64, fixed_alpha=0.2, log_std_bias=3.0)}
    with open(f"{out}/td3_update_torch.json", "w") as f:
        json.dump(td3_doc, f)
    with open(f"{out}/sac_update_torch.json", "w") as f:
        json.dump(sac_doc, f)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures")
