#!/usr/bin/env bash
# The figures the all-of-IsoGD projection assumes, measured on this machine: the 224-px detector's
# embed throughput (float32, mixed_float16), the paper-size head's training step, and MediaPipe
# prepare on the CPU. Under 5 minutes on one GPU; runs on a CPU too (slower; small counts and sizes
# through the options). Writes benchmarks/out/gpu_check/gpu_check.{json,md} (--out to change):
#
#   benchmarks/gpu_check.sh                               # as sized for one GPU
#   benchmarks/gpu_check.sh --prepare-videos 8 --embed-batches 4 --train-steps 3   # a CPU run
#   .venv/bin/python benchmarks/project_isogd.py --gpu-check benchmarks/out/gpu_check/gpu_check.json
#
# Options: benchmarks/gpu_check.py --help. PYTHON picks the interpreter (default .venv/bin/python).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
[[ -x $PYTHON ]] || PYTHON=python3
if command -v nvidia-smi > /dev/null; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | sed 's/^/gpu_check: /'
else
    echo "gpu_check: no nvidia-smi on this machine: a CPU run"
fi
exec "$PYTHON" benchmarks/gpu_check.py "$@"
