#!/usr/bin/env python3
"""numpy scale anchor for `core_math adapter`: one 6x6 LMS command + observe.

The same arithmetic as `adapter/bare_lms_math_baseline` in
space-core/benches/core_math.rs, per update: u = W t + b (command),
e = W o + b - u (prediction error on the observed delta), W -= mu e o^T,
b -= mu e (mu = 0.2), cycling over 256 pre-drawn targets (observed = 0.9 x
target). float64, one update per Python-level iteration (a control loop
runs one tick at a time, so there is nothing to vectorise over). Prints one
JSON object on stdout with the median ns per update over `--repeats` runs.
"""

import argparse
import json
import statistics
import sys
import time

import numpy as np


def run(n):
    rng = np.random.default_rng(1)
    w = np.eye(6) * 2.0
    b = np.zeros(6)
    targets = rng.uniform(-0.005, 0.005, size=(256, 6))
    obs = targets * 0.9
    mu = 0.2
    t0 = time.perf_counter()
    for i in range(n):
        k = i & 255
        t = targets[k]
        o = obs[k]
        u = w @ t + b
        e = w @ o + b - u
        w -= mu * np.outer(e, o)
        b -= mu * e
    return (time.perf_counter() - t0) / n * 1e9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--updates", type=int, default=50000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    run(2000)
    ns = [run(args.updates) for _ in range(args.repeats)]
    json.dump(
        {
            "numpy_version": np.__version__,
            "ns_per_update_median": statistics.median(ns),
            "ns_per_update_all": ns,
            "updates": args.updates,
        },
        sys.stdout,
        indent=1,
    )
    print()


if __name__ == "__main__":
    main()
