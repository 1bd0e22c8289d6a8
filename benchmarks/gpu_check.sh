#!/usr/bin/env bash
# Issue 7's GPU check, one device call (the device image has torch with CUDA but not MiniLM's 88 MB of
# weights, more than a call may carry, so the 32 prompts' encodings travel instead):
#   here:   python benchmarks/generation.py --save-encodings .gpu/encodings.safetensors   (.gpu/ is ignored)
#   device: bash benchmarks/gpu_check.sh .gpu/encodings.safetensors                      (carry [".gpu"])
# The device tests on the GPU, then generation.py's GPU mode (every model at batch 1 and 256, fp32 and
# bf16); its section, JSON and logs land in $OUT. Copy the section into benchmarks/RESULTS.md after.
set -euo pipefail
ENC=${1:?usage: benchmarks/gpu_check.sh ENCODINGS (written by generation.py --save-encodings)}
OUT=${OUT:-/tmp/trustmotion-gpu}
mkdir -p "$OUT"
export PYTHONPATH="$PWD/src:$PWD" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
python -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda)" | tee -a "$OUT/gpu.txt"
python -m pytest -q -p no:cacheprovider tests/test_devices.py 2>&1 | tee "$OUT/tests.log"
timeout "${BENCH_SECONDS:-420}" python benchmarks/generation.py --device cuda --encodings "$ENC" --case-seconds 3 \
  --results "$OUT/RESULTS.md" --json "$OUT/gpu.json" 2>&1 | tee "$OUT/bench.log"
