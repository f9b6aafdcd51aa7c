#!/usr/bin/env python3
"""Prints the README's claims table from two `space reproduce` results files.

    python3 bench/claims-table.py results/reproduce-full/results.json \
        results/reproduce-quick/results.json

One row per claim of the full run, in its order: what it measured, its 95 %
intervals with the size the rule needs, its verdict, then the quick run's
measurement and verdict for the same claim ("—" where the quick run lacks it).
"""

import json
import sys


def num(x, scale):
    if scale == "ratio":
        return f"{x:.2f}"
    if scale == "pp":
        return f"{x:+.0f}"
    return f"{x:+.2f}"


def interval(i):
    unit = {"ratio": "×", "pp": " pp", "mm": " mm"}[i["scale"]]
    lo, hi, need = (num(i[k], i["scale"]) for k in ("low", "high", "needed"))
    need_unit = "×" if i["scale"] == "ratio" else ""
    return f"[{lo}, {hi}]{unit}, needs ≥ {need}{need_unit}"


def verdict(c):
    v = c["verdict"].replace("_", " ")
    if v == "undecided":
        v = "undecided at this size"
    return v if v == "reproduced" else f"**{v}**"


def claims(path):
    r = json.load(open(path))
    return [(e["id"], c) for e in r["experiments"] for c in e["claims"]]


def main():
    full, quick = claims(sys.argv[1]), claims(sys.argv[2])
    q = {(eid, c["claim"]): c for eid, c in quick}
    print("| experiment | claim | full: measured | full: 95 % interval | full | quick: measured | quick |")
    print("|---|---|---|---|---|---|---|")
    for eid, c in full:
        ivs = "; ".join(interval(i) for i in c.get("intervals", []))
        qc = q.get((eid, c["claim"]))
        qm, qv = (qc["measured"], verdict(qc)) if qc else ("—", "—")
        print(f"| {eid} | {c['claim']} | {c['measured']} | {ivs} | {verdict(c)} | {qm} | {qv} |")


if __name__ == "__main__":
    main()
