# The README's main job: BC-seeded PPO on the passive walker, small enough for 2 CPU cores.
# Chosen to walk across seeds (issue 13): in one walkerjax.sweep, seeds 0-9 all walk 16.8-17.3 m
# with no falls in the deterministic evaluation; the unbatched `walkerjax train` walked with seeds 1
# and 2 but fell with seed 0 (README). Against the earlier settings (beta decaying to 0 at half of 1M
# steps, (64, 64) policy, sigma 0.1: 2 seeds of 5 fell) what helped is a constant, strong imitation
# term on the states PPO visits, and a policy that fits the FSM's switches better.
env: passive_walker
algo: ppo
bc_init: true          # behaviour cloning on FSM expert data first
bc_steps: 100000
bc_epochs: 30
policy_hidden: [128, 128, 128, 128]   # the (64, 64) "tiny" policy fits the FSM's switches too loosely
beta0: 20.0            # imitation weight beta(t) = beta0 * max(0, 1 - t / beta_decay), t in [0, 1]
beta_decay: 100.0      # i.e. about constant (20 -> 19.8): the expert labels the states PPO visits
total_steps: 500000
num_envs: 64
rollout_length: 32
epochs: 4
minibatches: 8
learning_rate: 1.0e-4
gamma: 0.999           # a 5 s horizon at 200 Hz; with 0.99 (0.5 s) a fall is hardly seen coming
init_std: 0.05         # explore close to the cloned gait
segments: 10
