"""MJX-JAX envs carry a :class:`walkerjax.envs.base.PhysicsState` between control steps, not the
whole ``mjx.Data``: the reference is plain ``mjx.step`` on one ``mjx.Data`` carried whole, which
the env's physics must match bit for bit (the dropped fields are all recomputed by every step)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from walkerjax.envs import make_env
from walkerjax.envs.base import APPLIED_FIELDS, STATE_FIELDS, PhysicsState

STEPS = 40


@pytest.mark.parametrize("name", ["passive_walker", "go1"])
def test_carried_state_steps_as_the_whole_mjx_data(name):
    env = make_env(name, backend="jax", auto_reset=False).unwrapped
    d0 = jax.jit(env.reset)(jax.random.PRNGKey(0)).pipeline_state
    assert isinstance(d0, PhysicsState)
    assert set(d0.derived) == set(APPLIED_FIELDS + env.derived_fields)
    d0 = d0.replace(xfrc_applied=d0.xfrc_applied.at[1, 0].set(5.0))   # an applied force carries on
    ctrl = 0.3 * jnp.sin(jnp.arange(env.mj_model.nu, dtype=jnp.float32))

    @jax.jit
    def carried(d):
        def control_step(d, _):
            d = env.physics_step(d, ctrl)[0]
            return d, d.qpos
        return jax.lax.scan(control_step, d, None, length=STEPS)

    @jax.jit
    def whole(d):
        full = mjx.make_data(env.mjx_model).replace(
            **{f: getattr(d, f) for f in STATE_FIELDS + APPLIED_FIELDS})

        def control_step(x, _):
            x = x.replace(ctrl=ctrl)
            x = jax.lax.fori_loop(0, env.n_substeps, lambda _, y: mjx.step(env.mjx_model, y), x)
            return x, x.qpos
        return jax.lax.scan(control_step, full, None, length=STEPS)

    (d, path), (ref, ref_path) = carried(d0), whole(d0)
    assert float(jnp.max(jnp.abs(path[-1] - path[0]))) > 1e-3        # the body moved
    np.testing.assert_array_equal(np.asarray(path), np.asarray(ref_path))
    for f in STATE_FIELDS + APPLIED_FIELDS + env.derived_fields:
        np.testing.assert_array_equal(np.asarray(getattr(d, f)), np.asarray(getattr(ref, f)), f)
    with pytest.raises(AttributeError, match="'efc_force' is not part of the physics state an env "
                                             "carries between steps.*derived_fields"):
        _ = d.efc_force


def test_reset_fills_the_derived_fields_by_the_forward_pass():
    env = make_env("passive_walker", backend="jax", auto_reset=False).unwrapped
    d = jax.jit(env.reset)(jax.random.PRNGKey(1)).pipeline_state
    full = mjx.forward(env.mjx_model, mjx.make_data(env.mjx_model).replace(qpos=d.qpos))
    assert float(jnp.max(jnp.abs(full.xpos))) > 0.1
    np.testing.assert_allclose(np.asarray(d.xpos), np.asarray(full.xpos), atol=1e-6)
