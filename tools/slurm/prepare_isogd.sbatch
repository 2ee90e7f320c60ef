#!/bin/bash
# All of ChaLearn IsoGD prepared on n machines: one Slurm array task per shard.
#
#   sbatch --array=0-7 tools/slurm/prepare_isogd.sbatch            # n = 8 shards
#   (or tools/slurm/submit_isogd.sh 8, which also queues the merge after the array)
#
# Each task prepares shard i/n of the record list (`--shard` is 1-based: task 0 -> 1/n),
# with one worker per ~1.15 cores of the node (`--workers auto`), and resumes where it
# stopped when the task is requeued. The shards are joined by merge_isogd.sbatch.
#
# Edit the paths (or export them before sbatch): IsoGD root, OpenPose JSON (optional:
# without it MediaPipe runs, ~2.5 CPU-s per video), output folder, the detector for
# --embed (optional: embeddings instead of crops, no crop on disk).
#SBATCH --job-name=stadnet-prepare
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --mem=32G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=logs/prepare-%A_%a.out

set -euo pipefail
ISOGD=${ISOGD:-/data/IsoGD}
OUT_DIR=${OUT_DIR:-/scratch/$USER/isogd}
CONFIG=${CONFIG:-chalearn}              # crop_size 224, crop_encoding jpeg (quality 90)
EMBED=${EMBED:-}                        # e.g. /scratch/$USER/static/static_detector.keras
POSE_ROOT=${POSE_ROOT:-}                # e.g. /data/IsoGD_openpose
SPLIT=${SPLIT:-paper}

SHARD="$((SLURM_ARRAY_TASK_ID + 1))/${SLURM_ARRAY_TASK_COUNT}"
mkdir -p "$OUT_DIR"
stadnet prepare --isogd "$ISOGD" --split "$SPLIT" --config "$CONFIG" --out "$OUT_DIR/features.h5" --shard "$SHARD" --workers auto --allow-failures --no-progress ${POSE_ROOT:+--pose-root "$POSE_ROOT"} ${EMBED:+--embed "$EMBED"}
