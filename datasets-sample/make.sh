#!/usr/bin/env bash
# Regenerates the sample datasets in this folder with the seeded `space record`
# command (without the Foxglove view, demos.mcap, to keep the repository
# small: `space record` writes one by default). Deterministic: the same commit gives the same episodes (bit for bit,
# whatever the thread count). Run from the repository root:
#   datasets-sample/make.sh
set -euo pipefail
cd "$(dirname "$0")/.."
space() { cargo run --release -q -p space-cli -- "$@"; }
# FR3 unit 1, DROID controller, 15 Hz: the quick start trains on this one.
space record --task pnp-box --robot fr3 --episodes 20 --seed 0 --compression zstd --no-view --overwrite --out datasets-sample/fr3-pnp-box
# UR5 unit 1, QP diff-IK controller, 15 Hz: a second embodiment for co-training.
space record --task pnp-box --robot ur5 --episodes 10 --seed 1000 --compression zstd --no-view --overwrite --out datasets-sample/ur5-pnp-box
ls -l datasets-sample/*/episodes.mcap
