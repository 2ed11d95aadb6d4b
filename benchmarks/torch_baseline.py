"""PyTorch eager baseline for MPNet training throughput (run by bench_mpnet.py).

The same PNet as mjxplan's (Linear layers 1280 ... 32 with PReLU, dropout
0.5 after each hidden layer but the last), the same optimizer (Adagrad at
0.01), the same loss (MSE) and batch size, trained the way MPNet's own code
does it: a Python loop over shuffled mini-batches, one forward/backward/step
per batch, eagerly. The data is already on the device (kinder to the
baseline than MPNet's per-batch host-to-device copies), and the loop only
synchronizes once per epoch.

    python benchmarks/torch_baseline.py --pairs 100000 --batch 100 --epochs 3
prints one JSON line: {"samples_per_second": ..., "epoch_seconds": [...], ...}
"""
from __future__ import annotations

import argparse
import json
import time

PNET = (1280, 1024, 896, 768, 512, 384, 256, 256, 128, 64, 32)


def build(din: int, dout: int, hidden=PNET, dropout: float = 0.5):
    import torch.nn as nn

    layers, prev = [], din
    for i, h in enumerate(hidden):
        layers += [nn.Linear(prev, h), nn.PReLU()]
        if i < len(hidden) - 1:
            layers.append(nn.Dropout(dropout))
        prev = h
    layers.append(nn.Linear(prev, dout))
    return nn.Sequential(*layers)


def main(argv=None) -> dict:
    import torch

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=100_000)
    p.add_argument("--envs", type=int, default=100)
    p.add_argument("--latent", type=int, default=28)
    p.add_argument("--dim", type=int, default=2, help="state representation size")
    p.add_argument("--batch", type=int, default=100)
    p.add_argument("--epochs", type=int, default=3, help="timed epochs (after one warm-up epoch)")
    p.add_argument("--hidden", type=str, default=",".join(map(str, PNET)))
    p.add_argument("--lr", type=float, default=0.01)
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tf32", action="store_true", help="allow TF32 matmuls (PyTorch's default is full float32)")
    a = p.parse_args(argv)
    torch.manual_seed(a.seed)
    torch.backends.cuda.matmul.allow_tf32 = a.tf32
    dev = torch.device(a.device)
    hidden = tuple(int(h) for h in a.hidden.split(","))
    net = build(a.latent + 2 * a.dim, a.dim, hidden).to(dev)
    opt = torch.optim.Adagrad(net.parameters(), lr=a.lr)
    loss_fn = torch.nn.MSELoss()
    latents = torch.randn(a.envs, a.latent, device=dev)
    env = torch.randint(0, a.envs, (a.pairs,), device=dev)
    cur, goal, nxt = (torch.rand(a.pairs, a.dim, device=dev) * 2 - 1 for _ in range(3))
    nb = a.pairs // a.batch

    def epoch() -> float:
        net.train()
        perm = torch.randperm(a.pairs, device=dev)
        last = None
        for b in range(nb):
            idx = perm[b * a.batch:(b + 1) * a.batch]
            x = torch.cat([latents[env[idx]], cur[idx], goal[idx]], dim=1)
            opt.zero_grad()
            loss = loss_fn(net(x), nxt[idx])
            loss.backward()
            opt.step()
            last = loss
        return float(last.detach())  # one synchronization per epoch

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    epoch()  # warm-up (cuDNN/cuBLAS handles, allocator)
    sync()
    times = []
    for _ in range(a.epochs):
        t0 = time.perf_counter()
        epoch()
        sync()
        times.append(time.perf_counter() - t0)
    best = min(times)
    out = {"framework": "torch " + torch.__version__, "device": str(dev) if dev.type != "cuda"
           else torch.cuda.get_device_name(dev), "batch": a.batch, "pairs": a.pairs, "steps_per_epoch": nb,
           "epoch_seconds": times, "samples_per_second": nb * a.batch / best, "tf32": a.tf32}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
