#!/usr/bin/env python3
"""PyTorch anchor for space-policy's `inference` bench: one observation -> one
16 x 7 action chunk.

The same work as `Policy::act` in space-policy/benches/inference.rs: the
32 observation features standardised by a per-feature mean and std, the MLP
32 -> 256 -> 256 -> 256 -> 112 (ReLU, float32), the 112 outputs
de-standardised. Batch 1, one thread (`torch.set_num_threads(1)`), CPU, under
`torch.no_grad()` and, as a second figure, `torch.inference_mode()`.

Each variant: 2000 warm-up calls, then `--repeats` windows of `--seconds`
each; the median window's time per call is reported. Prints one JSON object
on stdout.
"""

import argparse
import json
import statistics
import sys
import time

import torch

# The same network as the training anchor (this folder is on sys.path when
# the script runs as `python bench/torch_infer.py`).
from torch_mlp import make_net


def timed(call, seconds, repeats):
    for _ in range(2000):
        call()
    per_call = []
    for _ in range(repeats):
        n = 0
        t0 = time.perf_counter()
        while True:
            for _ in range(100):
                call()
            n += 100
            el = time.perf_counter() - t0
            if el >= seconds:
                break
        per_call.append(el / n)
    return statistics.median(per_call), per_call


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = make_net().eval()
    x_mean, x_std = torch.randn(1, 32), torch.rand(1, 32) + 0.5
    y_mean, y_std = torch.randn(1, 112), torch.rand(1, 112) + 0.5
    obs = torch.randn(1, 32)

    def act():
        z = net((obs - x_mean) / x_std)
        return z * y_std + y_mean

    out = {"torch_version": torch.__version__, "threads": 1, "batch": 1}
    with torch.no_grad():
        med, all_ = timed(act, args.seconds, args.repeats)
    out["no_grad_us_median"] = med * 1e6
    out["no_grad_us_all"] = [t * 1e6 for t in all_]
    with torch.inference_mode():
        med, all_ = timed(act, args.seconds, args.repeats)
    out["inference_mode_us_median"] = med * 1e6
    out["inference_mode_us_all"] = [t * 1e6 for t in all_]
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
