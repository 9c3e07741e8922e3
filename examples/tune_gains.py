# Adam on the gripper's log-gains (Kp1, Kp2, co-contraction ramp) with the closed loop's forward-mode gradient.
import jax
from jaxgripper import model, params, scenarios as gripper_scenarios, tune

jax.config.update("jax_enable_x64", True)
base = gripper_scenarios.base_params(params.design())
m, horizon = model.put_model(base), 0.4  # s: a 0.2 s grasp, then 0.2 s held (`tendonsim tune` runs 2.5 s)
train = gripper_scenarios.scenarios(jax.random.PRNGKey(0), 4, base, horizon)
g0 = tune.design_gains(base)
gains, history = tune.tune_gradient(tune.Problem(base, m, train, horizon), g0, tune.GradientRun(steps=3, batch=2))
print(f"design {tune.as_dict(g0)} -> tuned {tune.as_dict(gains)}; minibatch loss before each step: "
      + ", ".join(f"{v:.4f}" for v in history["loss"]))
