"""Clone quality per seed: algo=bc on passive_walker (the BC-seeded recipe's clone), evaluated."""
import json, sys, time
import numpy as np
import walkerjax as wj
grid = {"seed": [0, 1, 2, 3, 4, 5], "bc_epochs": [int(x) for x in sys.argv[1].split(",")]}
extra = dict(a.split("=") for a in sys.argv[2:])
cfg = wj.TrainConfig(env="passive_walker", algo="bc", num_envs=64, init_std=0.1, gamma=0.999,
                     backend="mujoco", checkpoint=False,
                     **{k: (int(float(v)) if k in ("bc_steps", "bc_batch_size", "bc_dagger_rounds") else float(v)) for k, v in extra.items()})
t = time.perf_counter()
res = wj.sweep(cfg, grid, keep_params=True, progress=False)
print(f"trained {time.perf_counter()-t:.0f} s", flush=True)
ev = res.evaluate(episodes=50)
out = []
for row, e in zip(res.rows, ev):
    print(row["seed"], row["bc_epochs"], f"{e['mean_distance']:.2f} m falls {e['fall_rate']:.2f}", flush=True)
    out.append({"seed": row["seed"], "bc_epochs": row["bc_epochs"], **{k: e[k] for k in ("mean_distance", "std_distance", "fall_rate")}})
json.dump(out, open(f"bc_clones_{sys.argv[1].replace(',','_')}_{'_'.join(sys.argv[2:])}.json", "w"), indent=1)
print(f"total {time.perf_counter()-t:.0f} s")
