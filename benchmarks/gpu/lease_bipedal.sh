#!/usr/bin/env bash
# One GPU lease: BipedalWalker env throughput (MJX JAX backend) and a PPO run on normal terrain.
# Run from the repo root on the GPU host after installing the MuJoCo wheels; writes under $OUT.
set -u
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
OUT=${OUT:-benchmarks/results}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
[ -n "${SKIP_THROUGHPUT:-}" ] || timeout 150 python3 benchmarks/env_throughput.py --envs bipedal_walker_hardcore bipedal_walker \
  --batches 4096 16384 --steps 100 --solver 4/8 2>&1 | grep -v -i warn | tee "$OUT/env_throughput.log"
timeout ${TRAIN_S:-330} python3 -m walkerjax train bipedal_walker --config examples/bipedal_walker.yaml \
  --out /tmp/bw_normal --set num_envs=${NENV:-4096} total_steps=${STEPS:-20000000} segments=${SEGMENTS:-10} \
  checkpoint=False --eval-episodes 100 --video none 2>&1 | grep -v -i warn | tee "$OUT/train_normal.log"
cp /tmp/bw_normal/result.json /tmp/bw_normal/metrics.csv "$OUT/" 2>/dev/null
tar -C /tmp -czf "$OUT/bw_normal_run.tgz" --exclude=checkpoints bw_normal 2>/dev/null
ls -la "$OUT"
