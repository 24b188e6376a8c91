#!/usr/bin/env bash
# One GPU lease: BipedalWalker PPO phases with examples/bipedal_transfer.py (its arguments are this
# script's). Run from the repo root on the GPU host after installing the MuJoCo wheels; the log,
# the evaluations and the normal run directories land under $OUT/bt.
set -u
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
timeout "${TRAIN_S:-540}" python3 examples/bipedal_transfer.py --out "$OUT/bt" "$@" 2>&1 \
  | grep -v -i warn | tee "$OUT/bipedal_ppo.log"
