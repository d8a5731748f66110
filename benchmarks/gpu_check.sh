#!/usr/bin/env bash
# The GPU check (issue 17): the full profile on one GPU -> OUT/gpu_check.json (train steps/s and peak
# memory, batch-1 latency and FPS at 2 vs 20 denoising steps, MC read-out overhead, EPDMS of a short run
# against constant velocity). Sized to finish in under 8 minutes on one H100-class GPU.
#
#   benchmarks/gpu_check.sh [--out DIR] [--tiny] [--train-budget-s S] [--data DIR]
#
# --tiny: the same code at the smoke profile on the CPU in seconds (run by the default test suite).
# Python: $PYTHON, else the repository's .venv, else python on PATH.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-}"
if [[ -z "$py" ]]; then
  if [[ -x "$repo/.venv/bin/python" ]]; then py="$repo/.venv/bin/python"; else py=python; fi
fi
args=("$@")
if [[ " $* " != *" --out "* && " $* " != *" --out="* ]]; then
  args+=(--out "$repo/bench-results")
fi
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-4}"
exec "$py" "$repo/benchmarks/gpu_check.py" "${args[@]}"
