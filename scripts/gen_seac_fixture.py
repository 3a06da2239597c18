#!/usr/bin/env python3
"""PyTorch reference values for one SEAC update (maces issue 38): `seac_update_torch.json`.

Three agents, each a categorical policy MLP 6-16-8-5 and a separate value MLP 6-16-8-1 (ReLU,
PyTorch's default nn.Linear init, torch.manual_seed(10 k) for agent k's policy and 10 k + 1
for its value net), each with a rollout of 5 steps (observations, actions, its own returns)
drawn by NumPy (seed 38). The behaviour log-probabilities are each sender's log pi_k(a|s)
under its own policy. Agent 0's update is the authors' (semitable/seac, seac/a2c.py,
A2C.update) line for line:

  advantages = returns_0 - V_0(obs_0); policy_loss = -(adv.detach() * logp_0).mean()
  value_loss = adv.pow(2).mean(); for each other agent k:
    other_adv = returns_k - V_0(obs_k); logp = log pi_0(a_k | obs_k)
    w = (logp.exp() / (behaviour_logp_k.exp() + 1e-7)).detach()
    seac_value_loss += (w * other_adv.pow(2)).mean()
    seac_policy_loss += (-w * logp * other_adv.detach()).mean()
  loss = policy_loss + vf * value_loss - ent * entropy_0 + seac_coef * seac_policy_loss
         + seac_coef * vf * seac_value_loss
  backward; clip_grad_norm_(all parameters, max_grad_norm); Adam(lr, eps=adam_eps).step()

in float32, with seac_coef 0.7 (not the default 1, so that the test sees it), the authors'
ent 0.01, vf 0.5, max_grad_norm 0.5, lr 3e-4, adam_eps 1e-3. Parameter layout per network:
each layer W[out][in] row-major then b[out]; an agent's parameters are its policy's then its
value net's (maces's PolicyNets layout). Records the loss, the importance weights, the
clipped gradient and its norm before clipping, and the parameters after the step.
Usage: gen_seac_fixture.py OUTDIR
"""
import json
import platform
import sys

import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)

OBS, ACTIONS, HIDDEN, STEPS, AGENTS = 6, 5, [16, 8], 5, 3
SEAC_COEF, ENT, VF, MAX_NORM, LR, EPS = 0.7, 0.01, 0.5, 0.5, 3e-4, 1e-3


def mlp(sizes, seed):
    torch.manual_seed(seed)
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def flat(net, grad=False):
    out = []
    for m in net:
        if isinstance(m, nn.Linear):
            w = m.weight.grad if grad else m.weight
            b = m.bias.grad if grad else m.bias
            out += w.detach().double().flatten().tolist() + b.detach().double().flatten().tolist()
    return out


def main(outdir):
    sizes = [OBS] + HIDDEN
    pis = [mlp(sizes + [ACTIONS], 10 * k) for k in range(AGENTS)]
    vfs = [mlp(sizes + [1], 10 * k + 1) for k in range(AGENTS)]
    rng = np.random.default_rng(38)
    rollouts = []
    for k in range(AGENTS):
        obs = torch.tensor(rng.uniform(-1, 1, size=(STEPS, OBS)), dtype=torch.float32)
        actions = torch.tensor(rng.integers(0, ACTIONS, size=STEPS))
        returns = torch.tensor(rng.uniform(-0.5, 1.5, size=STEPS), dtype=torch.float32)
        with torch.no_grad():
            behaviour = torch.distributions.Categorical(logits=pis[k](obs)).log_prob(actions)
        rollouts.append({"obs": obs, "actions": actions, "returns": returns, "logp": behaviour})
    pi, vf = pis[0], vfs[0]
    params = list(pi.parameters()) + list(vf.parameters())
    before = flat(pi) + flat(vf)
    opt = torch.optim.Adam(params, lr=LR, eps=EPS)
    own = rollouts[0]
    values = vf(own["obs"]).flatten()
    dist = torch.distributions.Categorical(logits=pi(own["obs"]))
    logp = dist.log_prob(own["actions"])
    adv = own["returns"] - values
    policy_loss = -(adv.detach() * logp).mean()
    value_loss = adv.pow(2).mean()
    entropy = dist.entropy().mean()
    seac_policy_loss, seac_value_loss, weights = 0, 0, []
    for k in range(1, AGENTS):
        r = rollouts[k]
        other_values = vf(r["obs"]).flatten()
        lp = torch.distributions.Categorical(logits=pi(r["obs"])).log_prob(r["actions"])
        other_adv = r["returns"] - other_values
        w = (lp.exp() / (r["logp"].exp() + 1e-7)).detach()
        weights.append(w.double().tolist())
        seac_value_loss = seac_value_loss + (w * other_adv.pow(2)).mean()
        seac_policy_loss = seac_policy_loss + (-w * lp * other_adv.detach()).mean()
    loss = (policy_loss + VF * value_loss - ENT * entropy + SEAC_COEF * seac_policy_loss
            + SEAC_COEF * VF * seac_value_loss)
    opt.zero_grad()
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(params, MAX_NORM)
    grad = flat(pi, True) + flat(vf, True)
    opt.step()
    out = {
        "header": {
            "description": __doc__,
            "torch": torch.__version__,
            "python": platform.python_version(),
            "obs_dim": OBS, "actions": ACTIONS, "hidden": HIDDEN, "steps": STEPS,
            "agents": AGENTS, "seac_coef": SEAC_COEF, "ent_coef": ENT, "vf_coef": VF,
            "max_grad_norm": MAX_NORM, "lr": LR, "adam_eps": EPS,
        },
        "rollouts": [{
            "obs": r["obs"].double().tolist(),
            "actions": r["actions"].tolist(),
            "returns": r["returns"].double().tolist(),
            "behaviour_log_probs": r["logp"].double().tolist(),
        } for r in rollouts],
        "params_before": before,
        "importance_weights": weights,
        "loss": float(loss.detach()),
        "grad_norm": float(norm),
        "clipped_grad": grad,
        "params_after": flat(pi) + flat(vf),
    }
    with open(f"{outdir}/seac_update_torch.json", "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
