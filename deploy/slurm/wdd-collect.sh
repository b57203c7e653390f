#!/usr/bin/env bash
# Merges the shards of a run once the array is done (exit 1, naming them, if any mesh is
# missing or failed):
#
#   jid=$(sbatch --parsable --array=0-15 --export=ALL,WDD_RUN=nightly-2026-12-12 deploy/slurm/wdd-array.sh)
#   sbatch --dependency=afterany:$jid --export=ALL,WDD_RUN=nightly-2026-12-12 deploy/slurm/wdd-collect.sh
#
#SBATCH --job-name=wdd-collect
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=01:00:00
#SBATCH --output=wdd-collect-%j.log
set -euo pipefail

WDD=${WDD:-wdd}
: "${WDD_RUN:?set WDD_RUN}"
WDD_CACHE=${WDD_CACHE:-s3://my-bucket/wdd}
WDD_OUT=${WDD_OUT:-results/$WDD_RUN}
WDD_LOCAL_CACHE=${WDD_LOCAL_CACHE:-${TMPDIR:-/tmp}/wdd-cache-${USER:-wdd}}
[[ -n "${WDD_ENV_FILE:-}" ]] && source "$WDD_ENV_FILE"
# With WDD_CACHE_SECRET_FILE set (as for wdd-array.sh), only records the shards wrote under
# the secret are merged.

mkdir -p "$WDD_OUT"
exec "$WDD" collect "$WDD_RUN" \
    --cache "$WDD_CACHE" \
    --local-cache "$WDD_LOCAL_CACHE" \
    --out "$WDD_OUT/curves.jsonl" \
    --summary "$WDD_OUT/collect.json"
