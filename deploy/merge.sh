#!/usr/bin/env bash
# Merge the shard folders $RUN/shard-* of one fanned-out `space` command into $RUN/merged
# (`space merge` checks that they are shards of one run and that none is missing or twice).
set -euo pipefail
: "${RUN:?set RUN to the folder holding the shard-* folders}"
SPACE=${SPACE:-space}
shopt -s nullglob
shards=("$RUN"/shard-*)
[ ${#shards[@]} -gt 0 ] || { echo "no $RUN/shard-* folders to merge" >&2; exit 1; }
exec "$SPACE" merge "${shards[@]}" --out "$RUN/merged"
