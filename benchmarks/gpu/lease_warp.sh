#!/usr/bin/env bash
# One GPU lease for the Warp backend: the Warp-vs-JAX checks (benchmarks/warp_gpu_check.py), the
# BipedalWalker hardcore env throughput on both backends, and `walkerjax bench` of the passive
# walker on both (physics, training, a 4-job sweep). Run from the repo root on the GPU host once
# mujoco, mujoco-mjx, mujoco-warp and warp-lang are importable; everything lands under $OUT, each
# step's JSON written as it goes. Steps are capped by `timeout` so the call ends inside its limit.
set -u
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import warp, mujoco, mujoco_warp, jax; print('warp', warp.config.version, 'mujoco', mujoco.__version__, 'jax', jax.__version__, jax.devices())" 2>&1 | tail -2 | tee "$OUT/versions.txt"
quiet() { grep -v -i -e warn -e "^Module " ; }
timeout "${CHECK_S:-170}" python3 benchmarks/warp_gpu_check.py --jobs 4 --num-envs 1024 2>&1 | quiet | tee "$OUT/warp_gpu_check.log"
timeout "${ENV_S:-170}" python3 benchmarks/env_throughput.py --envs bipedal_walker_hardcore --backends jax warp \
  --batches ${ENV_BATCHES:-16384 65536} --steps 100 --solver 4/8 2>&1 | quiet | tee "$OUT/env_throughput.log"
timeout "${BENCH_S:-200}" python3 -m walkerjax bench --envs passive_walker --backends warp jax --batches 4096 \
  --jobs 4 --no-brax --no-native ${BENCH_ARGS:-} --out "$OUT/bench" 2>&1 | quiet | tee "$OUT/bench.log"
ls -la "$OUT"
