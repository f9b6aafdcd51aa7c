#!/usr/bin/env python3
"""Prints where one `space reproduce` run's wall time went, as a Markdown table.

    python3 bench/profile-reproduce.py OUT/results.json [--title TEXT]

Reads the per-experiment `stages` that `space reproduce` writes into
results.json (recording, training, rollouts with their adapter calibrations;
the rest of an experiment's wall time is its own measurements: replays,
tracking runs, trajectory calibrations, and its report) and prints one row per
experiment and a total. Every figure comes from the file; a results file
written before the stage times existed is refused.
"""

import argparse
import json
import sys

STAGES = [("record_s", "recording"), ("train_s", "training"), ("eval_s", "rollouts")]


def profile_lines(results):
    """The Markdown lines of the stage table of one results.json (a dict)."""
    exps = results["experiments"]
    if not any("stages" in e for e in exps):
        raise ValueError("this results.json has no stage times (written before they existed)")
    head = "| experiment | wall | " + " | ".join(n for _, n in STAGES) + " | other |"
    lines = [head, "|---" * (len(STAGES) + 3) + "|"]
    total = {k: 0.0 for k, _ in STAGES}
    total_wall = 0.0
    for e in exps:
        st = e.get("stages", {})
        wall = e["wall_s"]
        vals = [st.get(k, 0.0) for k, _ in STAGES]
        other = max(wall - sum(vals), 0.0)
        for (k, _), v in zip(STAGES, vals):
            total[k] += v
        total_wall += wall
        cells = " | ".join(f"{v:.0f} s" for v in vals)
        lines.append(f"| {e['id']} | {wall:.0f} s | {cells} | {other:.0f} s |")
    vals = [total[k] for k, _ in STAGES]
    other = max(total_wall - sum(vals), 0.0)
    share = lambda v: f"{v:.0f} s ({100 * v / total_wall:.0f} %)" if total_wall > 0 else "0 s"
    lines.append(
        f"| **all** | **{total_wall:.0f} s** | "
        + " | ".join(f"**{share(v)}**" for v in vals)
        + f" | **{share(other)}** |"
    )
    return lines


def describe(results):
    """One line: preset, date, machine and whole-run wall time of a results.json."""
    p = results["preset"]
    return (
        f"`reproduce --{p['name']}` ({p['rollouts']} rollouts per condition, "
        f"{p['seeds']} training seed(s)), {results['date']} on {results['machine']}, "
        f"{results['wall_s']:.0f} s in all"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="a results.json written by `space reproduce`")
    args = ap.parse_args()
    with open(args.results) as f:
        results = json.load(f)
    try:
        lines = profile_lines(results)
    except ValueError as e:
        sys.exit(f"profile-reproduce.py: {args.results}: {e}")
    print(describe(results) + ":")
    print()
    print("\n".join(lines))


if __name__ == "__main__":
    main()
