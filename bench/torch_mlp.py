#!/usr/bin/env python3
"""PyTorch anchor for `train_throughput`: samples/s of one optimiser step.

Same network and step as space-policy/benches/train_throughput.rs: an MLP
32 -> 256 -> 256 -> 256 -> 112 (16 x 7 action chunk), ReLU, float32,
torch.optim.Adam (lr 1e-3, no weight decay, no clipping), masked MSE
(sum of squared errors over valid chunk entries / their count). Each step
draws a random batch (index gather) from 5000 pre-built samples (the Rust
side draws from 100 episodes x 50 steps), then forward, backward, Adam.

For each (batch, threads) case: torch.set_num_threads(threads), 30 warm-up
steps, then `--repeats` timed windows of `--seconds` each; the median
window's samples/s is reported. Prints one JSON object on stdout.
"""

import argparse
import json
import statistics
import sys
import time

import torch


def make_net():
    return torch.nn.Sequential(
        torch.nn.Linear(32, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 112),
    )


def case(batch, threads, seconds, repeats):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    n = 5000
    x_all = torch.randn(n, 32)
    y_all = torch.randn(n, 112) * 0.1
    # chunk entries past an episode's end are masked out (a few % of them)
    mask_all = (torch.rand(n, 16, 1) > 0.05).float().expand(n, 16, 7).reshape(n, 112)
    net = make_net()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(1)

    def step():
        idx = torch.randint(0, n, (batch,), generator=gen)
        x, y, m = x_all[idx], y_all[idx], mask_all[idx]
        pred = net(x)
        loss = ((pred - y) ** 2 * m).sum() / m.sum().clamp(min=1.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(30):
        step()
    rates = []
    for _ in range(repeats):
        steps = 0
        t0 = time.perf_counter()
        while True:
            step()
            steps += 1
            el = time.perf_counter() - t0
            if el >= seconds:
                break
        rates.append(steps * batch / el)
    return {
        "batch": batch,
        "threads": threads,
        "samples_per_s_median": statistics.median(rates),
        "samples_per_s_all": rates,
        "ms_per_step_median": batch / statistics.median(rates) * 1e3,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cases = []
    for batch in (64, 256):
        for threads in (1, 2):
            cases.append(case(batch, threads, args.seconds, args.repeats))
    out = {
        "torch_version": torch.__version__,
        "torch_config_parallel": torch.__config__.parallel_info().splitlines()[:6],
        "cuda_used": False,
        "cases": cases,
    }
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
