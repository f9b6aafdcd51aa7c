#!/usr/bin/env python3
"""The push height of each `sweep` rollout of a traced evaluation.

    python3 bench/push-height.py EVAL_DIR [EVAL_DIR ...]

EVAL_DIR is the output folder of `space eval --task sweep ... --trace` (its
results.json holds every rollout's `path_trace`: per tick the TCP position,
then the slab's, base frame, m). A rollout's push height is the median TCP
height over the ticks where the TCP is below 6 cm and within 12 cm (in x-y) of
the slab: the 2 cm slab is pushed, not passed over, when the fingers are
below its top. Prints, per folder, the successes' and the failures' push
heights (cm) and how far each failure moved the slab.
"""

import json
import math
import statistics
import sys


def push_height_cm(trace):
    zs = [
        p[2]
        for p in trace
        if p[2] < 0.06 and math.hypot(p[0] - p[3], p[1] - p[4]) < 0.12
    ]
    return statistics.median(zs) * 100 if zs else float("nan")


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for d in sys.argv[1:]:
        res = json.load(open(f"{d}/results.json"))
        outs = res["eval"]["outcomes"]
        if not outs or not outs[0].get("path_trace"):
            sys.exit(f"{d}: no path traces (run `space eval` with --trace)")
        ok, bad = [], []
        for o in outs:
            t = o["path_trace"]
            moved = math.hypot(t[-1][3] - t[0][3], t[-1][4] - t[0][4]) * 100
            (ok if o["success"] else bad).append((push_height_cm(t), moved))
        exec_ = res["eval"]["setting"]["exec"]
        print(f"{d} (exec {exec_}): {len(ok)} of {len(outs)} succeeded")
        for name, rows in (("successes", ok), ("failures", bad)):
            if rows:
                h = [r[0] for r in rows]
                print(
                    f"  {name}: push height median {statistics.median(h):.2f} cm, "
                    f"range {min(h):.2f}-{max(h):.2f} cm"
                    + (
                        "; slab moved " + ", ".join(f"{r[1]:.1f}" for r in rows) + " cm"
                        if name == "failures"
                        else ""
                    )
                )


if __name__ == "__main__":
    main()
