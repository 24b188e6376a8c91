# The 120-job grid of the original passive-walker study, as one config:
# 3 seeds x 2 reward scales x 4 learning rates x 5 architectures. Seeds, reward scales and learning
# rates are vmapped (24 jobs per compiled call); each architecture is one compiled call.
env: passive_walker
algo: ppo
total_steps: 5000000
num_envs: 1024
rollout_length: 32
grid:
  seed: [0, 1, 2]
  reward_scale: [0.5, 1.0]
  learning_rate: [1.0e-3, 5.0e-4, 1.0e-4, 1.0e-5]
  arch: [tiny, small, medium, deep, deepXL]
