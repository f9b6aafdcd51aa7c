#!/usr/bin/env bash
# Runs our Rust benchmarks and their Python anchors (MuJoCo, PyTorch, Python
# mcap, numpy) in one run on this machine and writes BENCHMARKS.md at the
# repository root.
#
#   bash bench/anchors.sh [--skip-reproduce] [--out FILE]
#
# --skip-reproduce   do not time `space reproduce --quick` (~7 minutes on the
#                    project's 2-core machine); its row then says so.
# --out FILE         write the report there instead of BENCHMARKS.md.
#
# Environment:
#   BENCH_VENV   the throwaway virtualenv for the anchors (default
#                /tmp/space-bench-venv; created when missing; ~6 GB with
#                PyPI's torch wheel and its CUDA packages, none used here)
#   BENCH_WORK   folder for logs, result JSON and data files (default: a new
#                /tmp/space-bench.XXXXXX); kept after the run
#   PYTHON       the interpreter that creates the venv (default python3)
#   BENCH_QUIET_LOAD, BENCH_QUIET_WAIT
#                before each section, wait up to BENCH_QUIET_WAIT seconds
#                (default 60) for the 1-minute load average to drop below
#                BENCH_QUIET_LOAD (default: CPUs + 0.5); the load each section
#                started under goes into the report
#
# Not part of CI (.ci/run does not call it) and the library has no Python
# dependency: everything Python lives in the venv and in bench/*.py.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

SKIP_REPRODUCE=0
OUT_MD="$ROOT/BENCHMARKS.md"
while [ $# -gt 0 ]; do
    case "$1" in
        --skip-reproduce) SKIP_REPRODUCE=1 ;;
        --out) OUT_MD="$2"; shift ;;
        -h|--help) sed -n '2,/^set -euo/{/^set -euo/!p}' "$0"; exit 0 ;;
        *) echo "unknown argument: $1" >&2; exit 2 ;;
    esac
    shift
done

VENV="${BENCH_VENV:-/tmp/space-bench-venv}"
WORK="${BENCH_WORK:-$(mktemp -d /tmp/space-bench.XXXXXX)}"
mkdir -p "$WORK/logs" "$WORK/results" "$WORK/criterion" "$WORK/data"
TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
CRIT="$TARGET_DIR/criterion"
PY="$VENV/bin/python"

log() { printf '[%s] %s\n' "$(date +%H:%M:%S)" "$*" >&2; }

# --- the throwaway virtualenv ---------------------------------------------
if [ ! -x "$PY" ]; then
    log "creating virtualenv $VENV"
    "${PYTHON:-python3}" -m venv "$VENV"
fi
log "installing the anchors' Python packages (a no-op when present)"
"$VENV/bin/pip" install -q --disable-pip-version-check \
    mujoco mcap mcap-ros2-support zstandard lz4 numpy torch \
    >"$WORK/logs/pip.log" 2>&1 || { cat "$WORK/logs/pip.log" >&2; exit 1; }
"$PY" -c 'import mujoco, mcap, zstandard, lz4, numpy, torch' \
    || { echo "the anchors' packages do not import in $VENV" >&2; exit 1; }

# --- build everything first, so no compilation overlaps a measurement ------
log "building benches, the read_throughput example and the CLI (release)"
cargo bench -p space-sim --bench physics_step --no-run >"$WORK/logs/build.log" 2>&1
cargo bench -p space-policy --bench train_throughput --bench inference --no-run >>"$WORK/logs/build.log" 2>&1
cargo bench -p space-core --bench mcap_read --bench core_math --no-run >>"$WORK/logs/build.log" 2>&1
cargo build --release -p space-core --example read_throughput >>"$WORK/logs/build.log" 2>&1
if [ "$SKIP_REPRODUCE" = 0 ]; then
    cargo build --release -p space-cli >>"$WORK/logs/build.log" 2>&1
fi

# Marks the start of a criterion run: report.py only accepts estimates.json
# files written after it.
mark() { touch "$WORK/results/mark-$1"; }
# Copies a criterion group's results out of the shared target dir.
keep_criterion() { cp -rp "$CRIT/$1" "$WORK/criterion/" ; }

uptime >"$WORK/results/load-start.txt"
: >"$WORK/results/load.txt"
QUIET_LOAD="${BENCH_QUIET_LOAD:-$(( $(nproc) )).5}"
QUIET_WAIT="${BENCH_QUIET_WAIT:-60}"
wait_quiet() {
    local waited=0
    while [ "$waited" -lt "$QUIET_WAIT" ] &&
        awk -v max="$QUIET_LOAD" '{ exit !($1 > max) }' /proc/loadavg; do
        sleep 5
        waited=$((waited + 5))
    done
    printf '%s\t%s\t%s\n' "$1" "$(cut -d' ' -f1-3 /proc/loadavg)" "$waited" \
        >>"$WORK/results/load.txt"
}

# --- 1. physics: ours and MuJoCo back to back, three alternating rounds ----
wait_quiet physics
for round in 1 2 3; do
    log "physics round $round: rapier (physics_step) then MuJoCo"
    cargo bench -p space-sim --bench physics_step -- nomatch_xyz \
        >"$WORK/logs/physics_ours_$round.log" 2>&1
    "$PY" bench/mujoco_fr3.py --urdf space-sim/robots/fr3.urdf \
        >"$WORK/results/mujoco_$round.json" 2>"$WORK/logs/mujoco_$round.log"
done

# --- 2. training throughput: criterion then PyTorch, three alternating rounds
wait_quiet training
for round in 1 2 3; do
    log "training round $round: train_throughput (criterion, ~40 s) then PyTorch (~60 s)"
    mark "train_$round"
    cargo bench -p space-policy --bench train_throughput >"$WORK/logs/train_ours_$round.log" 2>&1
    mkdir -p "$WORK/criterion/train-$round"
    cp -rp "$CRIT/train_step" "$WORK/criterion/train-$round/"
    "$PY" bench/torch_mlp.py >"$WORK/results/torch_$round.json" 2>"$WORK/logs/torch_$round.log"
done

# --- 2b. inference: one observation -> one 16 x 7 chunk, then PyTorch --------
wait_quiet inference
log "inference (criterion, ~10 s)"
mark inference
cargo bench -p space-policy --bench inference >"$WORK/logs/inference_ours.log" 2>&1
keep_criterion inference
log "PyTorch batch-1 inference anchor (~15 s)"
"$PY" bench/torch_infer.py >"$WORK/results/torch_infer.json" 2>"$WORK/logs/torch_infer.log"

# --- 3. MCAP read: the same files on both sides ----------------------------
wait_quiet mcap
log "mcap_read (criterion, steps group)"
mark mcap
cargo bench -p space-core --bench mcap_read -- mcap_read/steps >"$WORK/logs/mcap_bench.log" 2>&1
keep_criterion mcap_read_steps
MCAP_FILES=("$WORK/data/synthetic-None.mcap" "$WORK/data/synthetic-Lz4.mcap"
            "$WORK/data/synthetic-Zstd.mcap" "$ROOT/datasets-sample/fr3-pnp-box/episodes.mcap")
log "read_throughput example (Rust) on the shared files"
cargo run --release -q -p space-core --example read_throughput -- \
    --write "$WORK/data" --repeats 10 "$ROOT/datasets-sample/fr3-pnp-box/episodes.mcap" \
    >"$WORK/results/mcap_rust.jsonl" 2>"$WORK/logs/mcap_rust.log"
log "Python mcap anchor on the same files (~2 min)"
"$PY" bench/mcap_read.py --repeats 5 "${MCAP_FILES[@]}" \
    >"$WORK/results/mcap_python.json" 2>"$WORK/logs/mcap_python.log"

# --- 4. adapter update ------------------------------------------------------
# Three rounds: at tens of nanoseconds this machine's noise moves one run's
# ratio to the bare arithmetic by a third; the report takes the median round.
wait_quiet adapter
for round in 1 2 3; do
    log "adapter round $round: core_math adapter group (criterion, ~40 s)"
    mark "adapter_$round"
    cargo bench -p space-core --bench core_math -- adapter >"$WORK/logs/adapter_$round.log" 2>&1
    mkdir -p "$WORK/criterion/adapter-$round"
    cp -rp "$CRIT/adapter" "$WORK/criterion/adapter-$round/"
done
log "numpy LMS anchor"
"$PY" bench/numpy_lms.py >"$WORK/results/numpy_lms.json" 2>"$WORK/logs/numpy_lms.log"

# --- 4b. where a physics step's time goes (needs perf) ----------------------
if command -v perf >/dev/null 2>&1; then
    wait_quiet profile
    log "perf profile of one physics step (~30 s)"
    bash bench/profile-physics.sh 8 >"$WORK/results/profile-physics.md" 2>"$WORK/logs/profile.log" ||
        log "profile failed (see $WORK/logs/profile.log); its section is left out"
fi

# --- 5. reproduce --quick ---------------------------------------------------
if [ "$SKIP_REPRODUCE" = 0 ]; then
    wait_quiet reproduce
    log "space reproduce --quick (~7 min on an idle machine)"
    # The binary built above, run directly: `cargo run` could wait on the
    # shared target dir's lock inside the timed part.
    t0=$(date +%s.%N)
    "$TARGET_DIR/release/space" reproduce --quick --out "$WORK/reproduce" \
        >"$WORK/logs/reproduce.log" 2>&1
    t1=$(date +%s.%N)
    "$PY" -c "import json,sys; json.dump({'wall_s': float(sys.argv[2]) - float(sys.argv[1])}, sys.stdout)" \
        "$t0" "$t1" >"$WORK/results/reproduce.json"
fi
uptime >"$WORK/results/load-end.txt"

# --- the report -------------------------------------------------------------
{
    echo "date=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    cpu_info=$(lscpu)
    field() { sed -n "s/^$1: *//p" <<<"$cpu_info" | head -1; }
    echo "cpu=$(field 'Model name')"
    # "AMD EPYC" alone does not tell Zen 3 from Zen 5: family, model, L2 and
    # the widest SIMD the CPU offers (what our and the anchors' kernels pick).
    simd=$(grep -qw avx512f /proc/cpuinfo && echo AVX-512 || { grep -qw avx2 /proc/cpuinfo && echo AVX2 || echo "no AVX2"; })
    echo "cpu_detail=family $(field 'CPU family') model $(field 'Model'), L2 $(field 'L2 cache'), $simd"
    echo "cpus=$(nproc)"
    echo "mem=$(free -g | awk '/^Mem:/{print $2" GiB"}')"
    echo "rustc=$(rustc -V)"
    echo "python=$("$PY" -V 2>&1)"
    echo "git=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo ' (dirty tree)')"
    echo "skip_reproduce=$SKIP_REPRODUCE"
} >"$WORK/results/machine.txt"
"$PY" bench/report.py --work "$WORK" --root "$ROOT" --out "$OUT_MD"
log "wrote $OUT_MD (logs and data in $WORK)"
