#!/bin/bash
# All of ChaLearn IsoGD prepared on n machines: one Slurm array task per shard.
#
#   tools/slurm/submit_isogd.sh 8                                   # n = 8 shards + the merge
#   SHARDS=8 sbatch --array=0-7 tools/slurm/prepare_isogd.sbatch    # the shards alone
#   SHARDS=8 sbatch --array=1 tools/slurm/prepare_isogd.sbatch      # shard 2/8 again (it resumes)
#
# Array task k prepares shard k+1 of SHARDS (`--shard` is 1-based: task 0 -> 1/n) with one
# worker per ~1.15 cores of the node (`--workers auto`), and resumes where it stopped when
# the task is requeued or resubmitted. SHARDS defaults to the array's size, which is only
# right when the whole array is submitted at once: give it when resubmitting some tasks.
# The task's exit status goes to OUT_DIR/features.shard-i-of-n.exit (143 when Slurm ended
# it: scancel, time limit, preemption); merge_isogd.sbatch merges only when every shard
# wrote 0 there.
#
# Edit the paths (or export them before sbatch): IsoGD root, OpenPose JSON (optional:
# without it MediaPipe runs, ~2.5 CPU-s per video), output folder, the detector for
# --embed (optional: embeddings instead of crops, no crop on disk). WORKERS (default auto)
# and ALLOW_FAILURES (default yes: videos that fail are listed in the shard's failures CSV
# and the task still succeeds; no: one failed video fails the task, so the merge refuses).
#SBATCH --job-name=stadnet-prepare
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --mem=32G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=stadnet-prepare-%A_%a.out

set -euo pipefail
ISOGD=${ISOGD:-/data/IsoGD}
OUT_DIR=${OUT_DIR:-/scratch/$USER/isogd}
CONFIG=${CONFIG:-chalearn}              # crop_size 224, crop_encoding jpeg (quality 90)
EMBED=${EMBED:-}                        # e.g. /scratch/$USER/static/static_detector.keras
POSE_ROOT=${POSE_ROOT:-}                # e.g. /data/IsoGD_openpose
SPLIT=${SPLIT:-paper}
WORKERS=${WORKERS:-auto}
ALLOW_FAILURES=${ALLOW_FAILURES:-yes}

SHARDS=${SHARDS:-${SLURM_ARRAY_TASK_COUNT:?not an array task: submit with sbatch --array}}
INDEX=$((SLURM_ARRAY_TASK_ID + 1))
if ((INDEX < 1 || INDEX > SHARDS)); then
    echo "prepare_isogd: array task $((INDEX - 1)) is outside shards 1..$SHARDS (task ids are 0..$((SHARDS - 1)); give SHARDS=n when resubmitting some tasks). Received: task $((INDEX - 1)), SHARDS=$SHARDS" >&2
    exit 2
fi
mkdir -p "$OUT_DIR"
STATUS="$OUT_DIR/features.shard-$INDEX-of-$SHARDS.exit"
rm -f "$STATUS"
trap 'echo 143 > "$STATUS"; exit 143' TERM   # Slurm sends TERM first (KillWait before KILL)
code=0
stadnet prepare --isogd "$ISOGD" --split "$SPLIT" --config "$CONFIG" --out "$OUT_DIR/features.h5" --shard "$INDEX/$SHARDS" --workers "$WORKERS" --no-progress ${POSE_ROOT:+--pose-root "$POSE_ROOT"} ${EMBED:+--embed "$EMBED"} $([[ $ALLOW_FAILURES == no ]] || echo --allow-failures) || code=$?
echo "$code" > "$STATUS"
exit "$code"
