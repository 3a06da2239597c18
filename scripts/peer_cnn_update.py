#!/usr/bin/env python3
"""PyTorch CPU peer for `maces bench`: one Double-DQN update of a CNN on (4, 84, 84) at a
given batch, one thread, median milliseconds over repetitions. Prints one JSON line.

Networks: "nature" (conv 8x8/4 -> 32, 4x4/2 -> 64, 3x3/1 -> 64, FC 512, 4 actions) and
"small" (conv 8x8/4 -> 8, 4x4/2 -> 16, FC 64, 4 actions), the same as maces's.

--bf16 runs the forward passes and the loss under CPU autocast to bfloat16 (convolutions and
linear layers with bf16 inputs, f32 accumulation; f32 master weights and Adam), the peer of
maces's agent.precision = "bf16".
"""
import contextlib
import argparse, json, statistics, time
import torch
import torch.nn as nn

torch.set_num_threads(1)


def make(kind):
    if kind == "nature":
        return nn.Sequential(nn.Conv2d(4, 32, 8, 4), nn.ReLU(), nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
                             nn.Conv2d(64, 64, 3, 1), nn.ReLU(), nn.Flatten(), nn.Linear(3136, 512), nn.ReLU(),
                             nn.Linear(512, 4))
    return nn.Sequential(nn.Conv2d(4, 8, 8, 4), nn.ReLU(), nn.Conv2d(8, 16, 4, 2), nn.ReLU(), nn.Flatten(),
                         nn.Linear(1296, 64), nn.ReLU(), nn.Linear(64, 4))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--net", choices=["nature", "small"], default="nature")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--bf16", action="store_true")
    a = ap.parse_args()
    cast = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if a.bf16 else contextlib.nullcontext
    torch.manual_seed(0)
    net, tgt = make(a.net), make(a.net)
    tgt.load_state_dict(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=2e-4)
    s = torch.randint(0, 256, (a.batch, 4, 84, 84)).float() / 255
    s2 = torch.randint(0, 256, (a.batch, 4, 84, 84)).float() / 255
    act = torch.randint(0, 4, (a.batch,))
    r = torch.full((a.batch,), -0.01)
    d = torch.zeros(a.batch)
    times = []
    for _ in range(a.reps + 1):
        t = time.perf_counter()
        with torch.no_grad(), cast():
            a2 = net(s2).argmax(1, keepdim=True)
            y = r + 0.97 * (1 - d) * tgt(s2).gather(1, a2).squeeze(1).float()
        with cast():
            q = net(s).gather(1, act.unsqueeze(1)).squeeze(1).float()
        loss = ((q - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for p, tp in zip(net.parameters(), tgt.parameters()):
                tp.lerp_(p, 0.005)
        times.append((time.perf_counter() - t) * 1e3)
    print(json.dumps({"net": a.net, "batch": a.batch, "bf16": a.bf16, "ms_per_update": statistics.median(times[1:])}))


if __name__ == "__main__":
    main()
