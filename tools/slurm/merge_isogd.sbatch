#!/bin/bash
# Join the n shards of prepare_isogd.sbatch into one features (or --embed: embeddings) file.
#
#   sbatch --dependency=afterok:<array job id> --export=ALL,SHARDS=8 tools/slurm/merge_isogd.sbatch
#
# `stadnet merge` checks that shards 1..n of one run are all there, copies their stored
# bytes (crops are not decoded) and recomputes the pose statistics over the train split:
# the result equals one unsharded run. ~20 ms per video measured here (results.md).
#SBATCH --job-name=stadnet-merge
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --output=logs/merge-%j.out

set -euo pipefail
OUT_DIR=${OUT_DIR:-/scratch/$USER/isogd}
SHARDS=${SHARDS:?give SHARDS=n, the array size of prepare_isogd.sbatch}

stadnet merge --out "$OUT_DIR/features.h5" "$OUT_DIR"/features.shard-*-of-"$SHARDS".h5
