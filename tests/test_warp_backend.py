"""The ``backend="warp"`` seam: MJX's MuJoCo Warp implementation (here on the Warp CPU device)
drives the same env code and tracks the pure-JAX backend."""

import jax
import numpy as np
import pytest

import walkerjax as wj
from walkerjax.bench import expert_qpos

pytest.importorskip("warp")

N_ENVS, STEPS = 4, 400   # 2 s of walking at 200 Hz


def _walk(backend: str) -> np.ndarray:
    env = wj.make_env("passive_walker", backend=backend, warp_worlds=N_ENVS)
    expert = jax.vmap(env.unwrapped.expert_action)

    @jax.jit
    def run(keys):
        s = jax.vmap(env.reset)(keys)

        def body(s, _):
            s = jax.vmap(env.step)(s, expert(s))
            return s, s.metrics["x_position"]

        return jax.lax.scan(body, s, None, length=STEPS)[1]

    return np.asarray(run(jax.random.split(jax.random.PRNGKey(0), N_ENVS)))


def test_warp_backend_tracks_jax_backend():
    x_jax, x_warp = _walk("jax"), _walk("warp")
    assert np.all(x_jax[-1] > 2.0)                      # the expert walked in both
    # float32 on both sides, different solver code: measured max |dx| 1.9e-3 m after 2 s. With the
    # contact buffer sized for 1 world instead of 4 (the overflow bug this guards), one world
    # drifted by 7 cm.
    np.testing.assert_allclose(x_warp, x_jax, atol=5e-3)


def test_warp_worlds_must_be_positive():
    with pytest.raises(ValueError, match="warp_worlds"):
        wj.make_env("passive_walker", warp_worlds=0)


def test_bipedal_walker_on_warp_tracks_jax_backend():
    """The BipedalWalker's per-step model (motor torque caps as clutch frictionloss) and mocap
    contact slots reach MuJoCo Warp unchanged: 40 heuristic steps, 4 worlds, both backends."""
    q_jax, q_warp = (expert_qpos("bipedal_walker", b, N_ENVS, 40) for b in ("jax", "warp"))
    from walkerjax.envs.bipedal_walker import joint_angles
    swing = np.abs(joint_angles(q_jax[-1]) - joint_angles(q_jax[0])).max(-1)
    assert np.all(swing > 0.3)          # the heuristic lifted and swung a leg in every world
    # measured: 1.5e-6 after 10 steps, 2.4e-4 after 40 (float32, different solver code)
    np.testing.assert_allclose(q_warp, q_jax, atol=5e-3)


def test_sweep_on_warp_matches_the_job_run_alone():
    """A sweep on the Warp backend (2 seeds x 8 envs: one batch of 16 worlds, the shared contact
    buffers kept once for both jobs) gives the second job the curves it has when run alone with
    `train`. Before, MuJoCo Warp's single vmap level failed on the sweep's nested job x env axes."""
    cfg = wj.TrainConfig(env="passive_walker", backend="warp", total_steps=2 * 8 * 16, num_envs=8,
                         rollout_length=16, segments=1, epochs=1, minibatches=2)
    swept = wj.sweep(cfg, {"seed": [0, 1]}, progress=False)
    alone = wj.train(cfg.replace(seed=1), progress=False)
    # measured: rollout rewards equal to 8 digits, value losses within 1e-6 relative, policy losses
    # (near 0) within 1e-8 absolute: summation order in the batch
    for k in ("rollout_reward", "value_loss", "policy_loss"):
        np.testing.assert_allclose(swept.metrics[1][k], alone.metrics[k], rtol=1e-4, atol=1e-7)
    assert not np.allclose(swept.metrics[0]["rollout_reward"], swept.metrics[1]["rollout_reward"])


def test_warp_graph_mode_comes_from_the_environment(monkeypatch):
    """``$WALKERJAX_WARP_GRAPH_MODE`` (the diagnostic knob of benchmarks/warp_gpu_check.py) sets
    MuJoCo Warp's graph mode of a Warp env, and only that; a name that is no mode is refused."""
    from mujoco.mjx.warp import types as warp_types
    default = wj.make_env("passive_walker", backend="warp", warp_worlds=2).unwrapped
    monkeypatch.setenv("WALKERJAX_WARP_GRAPH_MODE", "none")
    env = wj.make_env("passive_walker", backend="warp", warp_worlds=2).unwrapped
    assert env.mjx_model.opt._impl.graph_mode == warp_types.GraphMode.NONE
    assert default.mjx_model.opt._impl.graph_mode == warp_types.GraphMode.JAX   # MJX's on a CPU
    monkeypatch.setenv("WALKERJAX_WARP_GRAPH_MODE", "FAST")
    with pytest.raises(ValueError, match="'FAST' is not a Warp graph mode; use one of .*NONE"):
        wj.make_env("passive_walker", backend="warp")
