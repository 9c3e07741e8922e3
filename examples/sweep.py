# 16 random grasps (object size, stiffness, mass, offset, setpoints, a push after release) in one vmapped call.
import jax
from jaxgripper import model, params, scenarios as gripper_scenarios
from tendonsim import sweep

jax.config.update("jax_enable_x64", True)
base = gripper_scenarios.base_params(params.design())
m, horizon = model.put_model(base), 1.0  # s: a 0.5 s grasp, then 0.5 s held by the fingers alone
scenarios = gripper_scenarios.scenarios(jax.random.PRNGKey(0), 16, base, horizon)
rows = sweep.run(lambda s: gripper_scenarios.run_one(base, m, s, horizon), scenarios, chunk=16, out_dir=None, config={},
                 in_axes=gripper_scenarios.IN_AXES)  # {metric: (16,) array}, one row per scenario
s = sweep.summary(rows)
print(f"{s['count']} scenarios, {s['diverged']} diverged, grasp lost in {s['flags']['grasp_lost']}; "
      f"median largest contact force {s['metrics']['max_contact_force']['median']:.2f} N")
