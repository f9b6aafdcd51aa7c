#!/usr/bin/env bash
# The defaults sweep of docs/learner.md: one task (not pnp-box), one set of
# demos, several `space train` settings, each run through
# bench/learner-grid.sh (3 training seeds, both policies).
#
#   bench/learner-sweep.sh [OUT] [TASK] [SEEDS] [ROLLOUTS]
#
# Settings are read one per line from $SWEEP (NAME=FLAGS), default below.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/learner-sweep}
TASK=${2:-stack}
SEEDS=${3:-3}
ROLLOUTS=${4:-30}
SWEEP=${SWEEP:-"per-channel=--action-scale per-channel
lever-1m=--lever-arm 1
lever-1m-noise-0.1=--lever-arm 1 --obs-noise 0.1
lever-1m-30-epochs=--lever-arm 1 --epochs 30
per-channel-30-epochs=--action-scale per-channel --epochs 30"}
cargo build --release -q -p space-cli
mkdir -p "$OUT/demos"
if [ ! -f "$OUT/demos/$TASK/episodes.mcap" ]; then
  target/release/space record --task "$TASK" --episodes 50 --seed 7 --out "$OUT/demos/$TASK" > /dev/null
fi
echo "$SWEEP" | while IFS='=' read -r name flags; do
  [ -z "$name" ] && continue
  run="$OUT/$name"
  mkdir -p "$run/$TASK"
  ln -sfn "$(realpath "$OUT/demos/$TASK")" "$run/$TASK/demos"
  echo "== $name: $flags"
  TRAIN_FLAGS="$flags" bench/learner-grid.sh "$run" "$TASK" "$SEEDS" "$ROLLOUTS" > "$run/log.txt"
  tail -n 2 "$run/table.md" | sed "s/^| $TASK /| $name /"
done
