# The gripper's open loop against its force loop on the same 4 grasps, each on its own drawn plant.
import jax
from jaxgripper import evaluation, params

jax.config.update("jax_enable_x64", True)
out = evaluation.evaluate(params.calibrated(), plant="uncertain", n=4, seed=17, horizon=1.0)  # 1 s: grasp, release
for c, v in out.values.items():
  print(c, "contact-force RMSE (N):", v["contact_force_rmse"].round(3), "held:", v["held"])
