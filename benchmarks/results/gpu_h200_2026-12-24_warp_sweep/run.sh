#!/usr/bin/env bash
# call B (Warp installed from /tmp/part + this call's part): Warp-sweep crash diagnosis, one graph
# mode per process, then hardcore transfer on Warp (3-seed sweep if a mode works, else one job)
set -u
export PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import warp, mujoco, mujoco_warp, jax; print('warp', warp.config.version, 'mujoco', mujoco.__version__, 'jax', jax.__version__, jax.devices())" 2>&1 | tail -1 | tee "$OUT/versions.txt"
ok=""
diag() {  # tag graph_mode [env...]
  tag=$1; m=$2; shift 2
  mkdir -p $OUT/diag_$tag
  env "$@" OUT=$OUT/diag_$tag CUDA_LAUNCH_BLOCKING=1 timeout 90 python3 benchmarks/warp_gpu_check.py --skip-tracking --jobs 2 --num-envs 8 --rollout-length 8 --graph-mode "$m" > $OUT/diag_$tag/log.txt 2>&1
  rc=$?; echo "$tag rc=$rc" | tee -a $OUT/diag.txt
  grep -v -i -e warn -e "^Module " $OUT/diag_$tag/log.txt | tail -4 | cut -c1-400
  [ $rc = 0 ]
}
T0=$(date +%s)
for spec in "WARP:WARP" "NONE:NONE" "nocmd:WARP:XLA_FLAGS=--xla_gpu_enable_command_buffer=" "JAX:JAX" "STAGED:WARP_STAGED"; do
  IFS=: read tag m e <<< "$spec"
  if diag $tag $m $e; then ok=$m; okenv=$e; break; fi
  [ $(( $(date +%s) - T0 )) -gt 200 ] && break
done
echo "working mode: '$ok' ($okenv)" | tee -a $OUT/diag.txt
HC="--config examples/bipedal_walker_hardcore.yaml --set init_from=examples/results/bw_finetune_best_cpu/from_h200_seed1/best_job backend=warp env.spawn=course"
left=$(( 560 - ($(date +%s) - T0) - 90 ))
echo "hardcore time limit $left s" | tee -a $OUT/diag.txt
if [ -n "$ok" ]; then
  env $okenv WALKERJAX_WARP_SWEEPS=1 WALKERJAX_WARP_GRAPH_MODE=$ok timeout $((left + 80)) python3 -m walkerjax sweep bipedal_walker_hardcore $HC num_envs=2048 total_steps=30000000 segments=30 --grid seed=0,1,2 --eval-episodes 100 --time-limit $left --out $OUT/hc > $OUT/hc.log 2>&1
else
  timeout $((left + 80)) python3 -m walkerjax sweep bipedal_walker_hardcore $HC num_envs=4096 total_steps=50000000 segments=25 --grid seed=0 --eval-episodes 100 --time-limit $left --out $OUT/hc > $OUT/hc.log 2>&1
fi
echo "rc=$?" >> $OUT/hc.log
grep -v -i warn $OUT/hc.log | grep -v "^group" | tail -20
ls -R $OUT | head -40
