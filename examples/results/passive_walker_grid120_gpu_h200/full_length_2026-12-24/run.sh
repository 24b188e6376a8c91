#!/usr/bin/env bash
# passive-walker grid120 full length, arch tiny+small (48 jobs); then Go1 PPO + prior at GPU scale
set -u
export PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
R=$OUT
timeout 340 python3 -m walkerjax sweep passive_walker --config examples/passive_walker_grid120.yaml \
  --set backend=jax --eval-episodes 100 --time-limit 300 --grid arch=tiny,small --out $R/grid_ts > $R/grid_ts.log 2>&1
echo "rc=$?" >> $R/grid_ts.log
grep -v -i warn $R/grid_ts.log | grep -v "^group" | tail -14
rm -rf $R/grid_ts/jobs $R/grid_ts/*/checkpoints 2>/dev/null
mkdir -p $R/go1 && (export OUT=$R/go1; timeout 210 python3 examples/go1_trpo_prior.py --total-steps 3000000 --num-envs 1024 --rollout-length 16 --seeds 0 1 2 --phase-obs --eval-episodes 20 --variants ppo_prior > $R/go1/go1.log 2>&1; echo "rc=$?" >> $R/go1/go1.log)
grep -v -i warn $R/go1/go1.log | grep -v "^group" | tail -10
du -sh $R; ls $R $R/grid_ts | head -30
