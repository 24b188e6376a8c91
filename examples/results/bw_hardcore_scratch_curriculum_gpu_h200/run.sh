#!/usr/bin/env bash
# hardcore from scratch by curriculum: obstacle_prob 0.1 (6 M), 0.4 (3 M), Gymnasium's hardcore (3 M); seeds 0-2
set -u
export PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
R=$OUT
timeout 575 python3 examples/bipedal_transfer.py --phases scratch --seeds 0 1 2 \
  --curriculum obstacle_prob=0.1:6000000 obstacle_prob=0.4:3000000 --hardcore-steps 3000000 \
  --set backend=jax segments=12 --eval-episodes 100 --stage-eval-episodes 20 \
  --time-limit 530 --eval-reserve 30 --out $R/hc_scur > $R/hc_scur.log 2>&1
echo "rc=$?" >> $R/hc_scur.log
grep -v -i warn $R/hc_scur.log | grep -v "^group" | tail -30
rm -rf $R/hc_scur/*/job*/checkpoints 2>/dev/null
du -sh $R
