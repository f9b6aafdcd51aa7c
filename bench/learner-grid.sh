#!/usr/bin/env bash
# The learner check of docs/learner.md: for each task, record demos with
# `space record` at its defaults, train a command policy and a Δp policy with
# `space train` at its defaults for several training seeds, evaluate each
# with `space eval` at its defaults (Δp through the adapter), and print one
# markdown row per task and policy: pooled success with its Wilson 95 %
# interval, the per-seed successes, and the held-out 1 − R² (mean over seeds).
#
#   bench/learner-grid.sh [OUT] [TASKS] [SEEDS] [ROLLOUTS] [DEMOS] [ROBOT]
#
# Defaults: out/learner-grid, all six tasks, 3 seeds, 50 rollouts, 50 demos,
# fr3. Extra `space train` flags can be given in $TRAIN_FLAGS, extra
# `space record` flags in $RECORD_FLAGS, extra `space eval` flags in
# $EVAL_FLAGS, a prebuilt binary in $SPACE_BIN. With REUSE_MODELS=1 a
# checkpoint already in OUT is evaluated again instead of retrained (training
# is deterministic: a retrained one is the same bits). About 1 min per task and seed on
# 2 cores (release build).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/learner-grid}
TASKS=${2:-"pnp-box stack sweep marker-to-cup marker-from-cup pnp-bowl"}
SEEDS=${3:-3}
ROLLOUTS=${4:-50}
DEMOS=${5:-50}
ROBOT=${6:-fr3}
# $SPACE_BIN: a prebuilt `space` to run instead (no build), e.g. a copy
# that a rebuild during the grid cannot replace.
if [ -n "${SPACE_BIN:-}" ]; then
  S=$SPACE_BIN
else
  cargo build --release -q -p space-cli
  S=target/release/space
fi
mkdir -p "$OUT"
ROWS="$OUT/runs.tsv"
: > "$ROWS"
for task in $TASKS; do
  data="$OUT/$task/demos"
  if [ ! -f "$data/episodes.mcap" ]; then
    # shellcheck disable=SC2086
    $S record --task "$task" --robot "$ROBOT" --episodes "$DEMOS" --seed 7 \
      ${RECORD_FLAGS:-} --out "$data" > /dev/null
  fi
  for kind in command delta; do
    for seed in $(seq 0 $((SEEDS - 1))); do
      run="$OUT/$task/$kind-$seed"
      if [ -z "${REUSE_MODELS:-}" ] || [ ! -f "$run/model/model.json" ]; then
        # shellcheck disable=SC2086
        $S train --source "$data:$kind" --seed "$seed" ${TRAIN_FLAGS:-} \
          --out "$run" --restart > /dev/null
      fi
      # shellcheck disable=SC2086
      $S eval --model "$run/model" --robot "$ROBOT" --rollouts "$ROLLOUTS" \
        ${EVAL_FLAGS:-} --out "$run/eval" > /dev/null
      ok=$(grep -o '"successes": [0-9]*' "$run/eval/results.json" | head -1 | grep -o '[0-9]*$')
      fvu=$(grep -o '"val_unexplained_variance": [-0-9.e]*' "$run/results.json" | grep -o '[-0-9.e]*$' || echo nan)
      printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$task" "$kind" "$seed" "$ok" "$ROLLOUTS" "$fvu" | tee -a "$ROWS"
    done
  done
done
echo
echo "| task | policy | success (pooled) | Wilson 95 % | per seed | held-out 1 − R² |"
echo "|---|---|---|---|---|---|"
awk -F'\t' '
  { k = $1 "\t" $2; if (!(k in n)) order[++m] = k;
    s[k] += $4; n[k] += $5; per[k] = per[k] (per[k] == "" ? "" : ", ") $4 "/" $5;
    f[k] += $6; c[k] += 1 }
  END {
    z = 1.959964
    for (i = 1; i <= m; i++) { k = order[i]; split(k, p, "\t")
      x = s[k]; t = n[k]; ph = x / t
      d = 1 + z*z/t; ctr = (ph + z*z/(2*t)) / d
      hw = z * sqrt(ph*(1-ph)/t + z*z/(4*t*t)) / d
      printf "| %s | %s | %d/%d = %.0f %% | %.0f–%.0f %% | %s | %.3f |\n",
        p[1], (p[2] == "delta" ? "Δp + adapter" : "command"), x, t, 100*ph,
        100*(ctr-hw), 100*(ctr+hw), per[k], f[k]/c[k] }
  }' "$ROWS" | tee "$OUT/table.md"
