"""The scratch-curriculum policy unchanged, on native MuJoCo (the fine-tuning's physics), 100
deterministic episodes on each of reset seeds 10,000-10,002 (the fine-tuned jobs' courses).

    python examples/results/bw_hardcore_scratch_levels_gpu_h100/finetune_cpu_1m/unchanged_native_eval.py
"""
import dataclasses, json
import numpy as np
from walkerjax.train import load_run
from walkerjax.training import Program
program, params = load_run("examples/results/bw_hardcore_scratch_levels_gpu_h100/best_job")
cfg = dataclasses.replace(program.config, backend="mujoco")
out = {}
for seed, (summary, _) in zip((10000, 10001, 10002), Program(cfg).evaluate([params] * 3, [10000, 10001, 10002], 100)):
    out[seed] = {k: summary[k] for k in ("mean_return", "std_return", "fall_rate", "finish_rate", "mean_distance")}
    print(seed, out[seed], flush=True)
r = [v["mean_return"] for v in out.values()]
print("mean over the three sets %.1f +- %.1f" % (np.mean(r), np.std(r, ddof=1)))
json.dump(out, open("examples/results/bw_hardcore_scratch_levels_gpu_h100/finetune_cpu_1m/unchanged_native_eval.json", "w"), indent=1)
