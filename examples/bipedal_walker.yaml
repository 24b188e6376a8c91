# BipedalWalker-v3 (normal terrain) with PPO, the recipe of the original study: tanh-squashed
# Gaussian with state-dependent std, entropy coefficient annealed to 0, running observation and
# reward normalisation, advantage standardisation, cosine learning-rate decay.
#   walkerjax train bipedal_walker --config examples/bipedal_walker.yaml --out runs/bw_normal
# GPU scale as written (1024 envs); on a CPU use e.g. --set num_envs=32 rollout_length=256.
# gamma 0.999 and many gradient steps per sample made it walk in a CPU run with
# --set num_envs=32 rollout_length=256 epochs=10 minibatches=32 (README "BipedalWalker PPO: the
# recipe that walks"); this GPU shape (256 steps of 2,048 samples per 65k-step batch) has not run
# yet. gamma 0.99 with 32 steps per 65k batch only shuffled (35 after 40M steps on an H100).
# ent_coef 1e-2 instead of 1e-3 helped one seed of three on the CPU (README "a ten times larger
# entropy bonus"); too few seeds to change it here. init_std 1.0 made the other seeds walk but not
# seed 2 (README "initial std 1.0"): at 5 M steps one of seeds 0-2 fails in each setting tried;
# the recipe walks in 5 of seeds 0-5.
env: bipedal_walker
algo: ppo
total_steps: 50000000
num_envs: 1024
rollout_length: 64
epochs: 8
minibatches: 32
segments: 20
policy_hidden: [256, 256]
value_hidden: [256, 256]
state_dependent_std: true
squash: true
init_std: 0.5
normalize_obs: true
normalize_advantage: true
normalize_reward: true
learning_rate: 3.0e-4
lr_schedule: cosine
clip_eps: 0.2
gamma: 0.999
gae_lambda: 0.95
ent_coef: 1.0e-3
ent_coef_final: 0.0
ent_schedule: linear
max_grad_norm: 0.5
