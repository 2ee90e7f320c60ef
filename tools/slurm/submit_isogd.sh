#!/bin/bash
# Queue the n prepare shards and the merge that waits for all of them: tools/slurm/submit_isogd.sh N
set -euo pipefail
SHARDS=${1:?usage: submit_isogd.sh N (number of shards / array tasks)}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p logs
ARRAY=$(sbatch --parsable --array=0-$((SHARDS - 1)) "$HERE/prepare_isogd.sbatch")
sbatch --dependency=afterok:"${ARRAY%%;*}" --export=ALL,SHARDS="$SHARDS" "$HERE/merge_isogd.sbatch"
