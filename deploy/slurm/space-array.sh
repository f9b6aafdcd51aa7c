#!/usr/bin/env bash
# One task of a Slurm job array: runs its shard of a `space` command (record, eval or
# reproduce) into $RUN/shard-<array task id>. `--shard auto` reads the shard from Slurm's
# SLURM_ARRAY_TASK_ID / _MIN / _STEP / _COUNT. Submit it with deploy/slurm/submit.sh, which
# also queues the merge; or by hand:
#
#   RUN=/shared/runs/quick sbatch --array=0-3 deploy/slurm/space-array.sh reproduce --quick
#
# RUN must be a folder every node can write (a shared file system). SPACE names the binary
# (default: `space` on PATH; build it with `cargo install --path space-cli`).
#SBATCH --job-name=space
#SBATCH --cpus-per-task=2
#SBATCH --output=%x-%A_%a.log
set -euo pipefail
: "${RUN:?set RUN to a folder that every task can write}"
: "${SLURM_ARRAY_TASK_ID:?run this as a Slurm job array (sbatch --array=0-N ...)}"
[ $# -ge 1 ] || { echo "usage: space-array.sh COMMAND [FLAGS...]" >&2; exit 2; }
SPACE=${SPACE:-space}
command=$1
shift
exec "$SPACE" "$command" --shard auto --threads "${SLURM_CPUS_PER_TASK:-2}" \
    --out "$RUN/shard-$SLURM_ARRAY_TASK_ID" "$@"
