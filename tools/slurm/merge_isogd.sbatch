#!/bin/bash
# Join the n shards of prepare_isogd.sbatch into one features (or --embed: embeddings) file.
#
#   sbatch --dependency=afterany:<array job id> --export=ALL,SHARDS=8 tools/slurm/merge_isogd.sbatch
#
# Queued `afterany` (submit_isogd.sh does): it runs once every array task has ended, however
# it ended, and merges only when every shard's task wrote exit status 0 to
# OUT_DIR/features.shard-i-of-n.exit. Otherwise it writes nothing and fails with one line
# naming the shards that did not succeed and how to resubmit them. (`afterok` would leave
# the merge pending forever, reason DependencyNeverSatisfied, as soon as one task failed.)
# `stadnet merge` then checks that shards 1..n of one run are all there, copies their stored
# bytes (crops are not decoded) and recomputes the pose statistics over the train split:
# the result equals one unsharded run. ~20 ms per video measured here (results.md).
#SBATCH --job-name=stadnet-merge
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --output=stadnet-merge-%j.out

set -euo pipefail
OUT_DIR=${OUT_DIR:-/scratch/$USER/isogd}
SHARDS=${SHARDS:?give SHARDS=n, the array size of prepare_isogd.sbatch}

shards=() failed=() tasks=() statuses=()
for ((index = 1; index <= SHARDS; index++)); do
    shards+=("$OUT_DIR/features.shard-$index-of-$SHARDS.h5")
    status_file="$OUT_DIR/features.shard-$index-of-$SHARDS.exit"
    status=$(cat "$status_file" 2> /dev/null || echo none)
    statuses+=("$status")
    if [[ $status != 0 ]]; then
        case $status in
            none) why="no exit status: not run, still running or killed" ;;
            143) why="exit 143: ended by Slurm, scancel or time limit" ;;
            *) why="exit $status" ;;
        esac
        failed+=("$index/$SHARDS ($why)")
        tasks+=("$((index - 1))")
    fi
done
if ((${#failed[@]})); then
    which=$(printf '%s; ' "${failed[@]}")
    noun=shard && ((${#failed[@]} > 1)) && noun=shards
    echo "merge_isogd: refused, nothing merged: $noun ${which%; } did not succeed (logs: stadnet-prepare-${PREPARE_JOB:-<array job>}_<task>.out); resubmit them with TASKS=$(IFS=,; echo "${tasks[*]}") tools/slurm/submit_isogd.sh $SHARDS. Received: exit statuses ${statuses[*]}" >&2
    exit 1
fi
stadnet merge --out "$OUT_DIR/features.h5" "${shards[@]}"
