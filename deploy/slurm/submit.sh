#!/usr/bin/env bash
# Fan a `space` command out as a Slurm job array of N tasks, then merge the shards once all
# have succeeded (a job that depends on the array):
#
#   RUN=/shared/runs/quick deploy/slurm/submit.sh 4 reproduce --quick
#
# leaves $RUN/shard-0 … $RUN/shard-3 and the merged result in $RUN/merged (for reproduce:
# report.md, results.json, plots/). Extra sbatch options go in SBATCH_ARGS, e.g.
# SBATCH_ARGS="--partition=cpu --time=02:00:00".
set -euo pipefail
: "${RUN:?set RUN to a folder that every task can write}"
[ $# -ge 2 ] || { echo "usage: submit.sh N COMMAND [FLAGS...]" >&2; exit 2; }
n=$1
shift
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$RUN"
# shellcheck disable=SC2086 # SBATCH_ARGS is a list of options
array=$(sbatch --parsable ${SBATCH_ARGS:-} --array=0-$((n - 1)) "$here/space-array.sh" "$@")
# shellcheck disable=SC2086
sbatch --parsable ${SBATCH_ARGS:-} --dependency=afterok:"${array%%;*}" --job-name=space-merge \
    --output="$RUN/merge-%j.log" --wrap "$here/../merge.sh"
echo "array job $array; results will be in $RUN/merged"
