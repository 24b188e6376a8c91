#!/usr/bin/env bash
# One GPU lease: what carrying a PhysicsState instead of the whole mjx.Data saves on MJX-JAX
# (benchmarks/carried_state.py); where a training iteration's time goes (benchmarks/learner_profile.py,
# whose programs return all they compute) at 4,096 and 16,384 envs on MJX-JAX and, when
# mujoco_warp imports, on MuJoCo Warp; then the 24-job sweep against one job of 24,576 envs
# (walkerjax bench); then where the compile time goes at 4,096 envs (benchmarks/compile_breakdown.py:
# tracing and lowering against XLA, cold and from the persistent cache).
# Run from the repo root on the GPU host after installing the MuJoCo wheels; JSON and logs land
# in $OUT as each step ends, each step capped by `timeout` so the call ends inside its limit.
set -u
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
quiet() { grep -v -i -e warn -e "^Module " ; }
backends=jax
python3 -c "import mujoco_warp" 2>/dev/null && backends="jax warp"
(cd benchmarks && timeout "${CARRIED_S:-240}" python3 carried_state.py --env passive_walker \
  --batches ${CARRIED_BATCHES:-4096} 2>&1 | quiet | tee "$OUT/carried_state.log")
(cd benchmarks && timeout "${PROFILE_S:-300}" python3 learner_profile.py --backends $backends \
  --batches ${PROFILE_BATCHES:-4096 16384} --name learner_profile 2>&1 | quiet | tee "$OUT/learner_profile.log")
timeout "${SWEEP_S:-240}" python3 -m walkerjax bench --envs passive_walker --backends jax \
  --batches 24576 --jobs 24 --no-cached-run --no-native --no-brax --out "$OUT/bench24" 2>&1 \
  | quiet | tee "$OUT/bench24.log"
(cd benchmarks && timeout "${COMPILE_S:-200}" python3 compile_breakdown.py --env passive_walker \
  --num-envs 4096 2>&1 | quiet | tee "$OUT/compile_breakdown.log")
ls -la "$OUT"
