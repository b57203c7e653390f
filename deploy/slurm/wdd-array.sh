#!/usr/bin/env bash
# wdd ingest of one collection as a SLURM job array: one task per shard, all tasks sharing one
# cache (an object store, or a folder on a shared filesystem). Submit with the run's name:
#
#   sbatch --array=0-15 --export=ALL,WDD_RUN=nightly-2026-12-12 deploy/slurm/wdd-array.sh
#
# The array must be 0..N-1 where N = WDD_SHARDS (default: the array's task count). Rerun a
# failed shard with the same run name and shard count:
#
#   sbatch --array=5 --export=ALL,WDD_RUN=nightly-2026-12-12,WDD_SHARDS=16 deploy/slurm/wdd-array.sh
#
#SBATCH --job-name=wdd-ingest
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=12:00:00
#SBATCH --output=wdd-%A_%a.log
set -euo pipefail

WDD=${WDD:-wdd}                                   # the binary (cargo install --path . puts it on PATH)
: "${WDD_RUN:?set WDD_RUN, e.g. --export=ALL,WDD_RUN=nightly-\$(date +%F)}"
WDD_INPUT=${WDD_INPUT:-/shared/meshes}            # folder or manifest CSV
WDD_CACHE=${WDD_CACHE:-s3://my-bucket/wdd}        # or a folder on a shared filesystem
WDD_LOCAL_CACHE=${WDD_LOCAL_CACHE:-${TMPDIR:-/tmp}/wdd-cache-${USER:-wdd}}
# Credentials: AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY / AWS_REGION (and AWS_ENDPOINT for
# S3-compatible stores), GOOGLE_SERVICE_ACCOUNT, or AZURE_STORAGE_ACCOUNT_NAME / _KEY, from
# the submitting environment (--export=ALL) or a file sourced here.
[[ -n "${WDD_ENV_FILE:-}" ]] && source "$WDD_ENV_FILE"
# The cache secret (docs/cluster.md, "Who may write"): a file only you can read, e.g.
#   umask 077; head -c 32 /dev/urandom | base64 > ~/.config/wdd/cache.secret
# exported as WDD_CACHE_SECRET_FILE (its path, never the secret itself, on the submit line:
# --export=ALL,WDD_CACHE_SECRET_FILE=...). wdd refuses a secret file others can read.

export WDD_SHARDS=${WDD_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?not inside a job array}}
exec "$WDD" --threads "${SLURM_CPUS_PER_TASK:-2}" ingest "$WDD_INPUT" \
    --run "$WDD_RUN" \
    --cache "$WDD_CACHE" \
    --local-cache "$WDD_LOCAL_CACHE" \
    ${WDD_CONFIG:+--config "$WDD_CONFIG"}
