#!/bin/bash
# Queue the n prepare shards and the merge that waits for all of them:
#
#   tools/slurm/submit_isogd.sh N [sbatch options]        # e.g. --partition=cpu --account=me
#   TASKS=1,4 tools/slurm/submit_isogd.sh N [options]     # tasks 1 and 4 (shards 2/N, 5/N) again + the merge
#
# The sbatch options (partition, account, --cpus-per-task, --mem, --time ...) are given to
# both jobs and override the #SBATCH lines. The merge is queued afterany: it runs when every
# task has ended and refuses, with one line, unless every shard succeeded (merge_isogd.sbatch).
# Logs: stadnet-prepare-<array job>_<task>.out and stadnet-merge-<job>.out in this directory.
set -euo pipefail
SHARDS=${1:?usage: submit_isogd.sh N [sbatch options] (N: number of shards / array tasks)}
shift
if ! [[ $SHARDS =~ ^[1-9][0-9]*$ ]]; then
    echo "submit_isogd.sh: N must be a number of shards >= 1. Received: $SHARDS" >&2
    exit 2
fi
TASKS=${TASKS:-0-$((SHARDS - 1))}
HERE=$(cd "$(dirname "$0")" && pwd)
ARRAY=$(sbatch --parsable --array="$TASKS" --export=ALL,SHARDS="$SHARDS" "$@" "$HERE/prepare_isogd.sbatch")
ARRAY=${ARRAY%%;*}   # --parsable prints "jobid" or "jobid;cluster"
MERGE=$(sbatch --parsable --dependency=afterany:"$ARRAY" --export=ALL,SHARDS="$SHARDS",PREPARE_JOB="$ARRAY" "$@" \
    "$HERE/merge_isogd.sbatch")
echo "submit_isogd: prepare array job $ARRAY (tasks $TASKS = shards i/$SHARDS, i = task + 1), merge job ${MERGE%%;*} (afterany)"
