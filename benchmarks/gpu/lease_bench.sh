#!/usr/bin/env bash
# One GPU lease: `walkerjax bench` (its arguments are this script's; default: the passive walker
# at 4,096 and 16,384 envs, MJX-JAX, 4-job sweep rows). Run from the repo
# root on the GPU host after installing the MuJoCo wheels; bench.json / .md / .png land in
# $OUT/bench, and the rows measured so far in $OUT/bench/bench.partial.jsonl if time runs out.
set -u
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
args=("$@")
[ ${#args[@]} -eq 0 ] && args=(--envs passive_walker --backends jax --batches 4096 16384 --jobs 4)
timeout "${BENCH_S:-560}" python3 -m walkerjax bench --out "$OUT/bench" "${args[@]}" 2>&1 \
  | grep -v -i warn | tee "$OUT/bench.log"
