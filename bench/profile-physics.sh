#!/usr/bin/env bash
# Profiles one physics step of the rapier plant (FR3 + table + box, 1 kHz, the
# `step/1x4` case of space-sim's physics_step bench) with `perf` and prints the
# share of CPU time of each stage: rapier's multibody dynamics (mass-matrix
# assembly, its LU factorisation and solves), multibody forward kinematics and
# Jacobians, contact detection, the constraint solver, rapier's pipeline glue,
# memory traffic (memset/memmove/allocation) and our plant code.
#
#   bash bench/profile-physics.sh [SECONDS]      (default 8)
#
# Needs `perf` (linux-perf). Not part of CI. Percentages are of the samples in
# the bench process; criterion's own overhead is in "other".
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
SECONDS_TO_PROFILE=${1:-8}
BIN=$(cargo bench -p space-sim --bench physics_step --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("target",{}).get("name")=="physics_step" and m.get("executable"):
        print(m["executable"])')
WORK=$(mktemp -d /tmp/space-profile.XXXXXX)
perf record -F 1999 -o "$WORK/perf.data" -- "$BIN" --bench --profile-time "$SECONDS_TO_PROFILE" 'step/1x4$' >"$WORK/run.log" 2>&1
perf report -i "$WORK/perf.data" --stdio --no-children --sort symbol -g none 2>/dev/null |
    grep -v '^#' | grep '%' >"$WORK/symbols.txt"
python3 - "$WORK/symbols.txt" <<'PY'
import re, sys
stages = [
    ("multibody dynamics: mass-matrix assembly (update_mass_matrix, J^T M J quadform), LU factorisation and solves, accelerations and velocities",
     r"update_mass_matrix|quadform|linalg::lu|update_acceleration|update_velocities"),
    ("multibody forward kinematics and Jacobians", r"forward_kinematics|body_to_parent|MultibodyJoint::jacobian"),
    ("contact detection (narrow and broad phase, manifolds)", r"narrow_phase|contact_manifold|query_dispatcher|parry3d|bvh|compute_aabb|ContactPair"),
    ("constraint solver (contacts, joint limits and friction)", r"solver|joint_constraint|interaction_groups|unit_joint_friction"),
    ("rapier pipeline glue (step, user changes)", r"physics_pipeline|user_changes|PhysicsPipeline"),
    ("memory: memset, memmove, allocation", r"memset|memmove|__rust_alloc|__rust_dealloc|malloc|free|from_iter"),
    ("space-sim plant code", r"space_sim::"),
]
total = {name: 0.0 for name, _ in stages}
other = 0.0
for line in open(sys.argv[1]):
    m = re.match(r"\s*([\d.]+)%\s+\[[.k]\]\s+(.*)", line)
    if not m:
        continue
    pct, sym = float(m.group(1)), m.group(2)
    for name, pat in stages:
        if re.search(pat, sym):
            total[name] += pct
            break
    else:
        other += pct
print("| stage | share of one step's CPU time |")
print("|---|---|")
for name, _ in stages:
    print(f"| {name} | {total[name]:.1f} % |")
print(f"| other (each symbol below ~0.4 %, criterion) | {other:.1f} % |")
PY
echo "(perf data and the symbol list: $WORK)"
