# Fit the gripper's spring coefficient a (N/m^2) to a bench log, here simulated from a stiffer spring.
import jax
import jax.numpy as jnp
from jaxgripper import params
from tendonsim.sysid import experiments, fit, logs

jax.config.update("jax_enable_x64", True)  # statics and fits run in float64
bench = params.design().replace(spring_a=jnp.asarray(2.6e4))  # the "real" spring (design: 2e4)
cols, noise = experiments.simulate(bench, "gripper", "spring_force_deflection", jax.random.PRNGKey(0))
logs.write("spring.csv", "gripper", "spring_force_deflection", cols, noise, {"bench": "example"}, overwrite=True)
p, items = params.design(), fit.parse(params.GripperParams, ["spring_a"])
residual = experiments.log_residual(p, [logs.load("spring.csv")], items, fit.apply)
z, cost = fit.levenberg_marquardt(lambda z: residual(fit.decode(items, z)), fit.encode(items, fit.values(p, items)))
print(f"fitted spring_a = {float(fit.decode(items, z)[0]):.5g} N/m^2 (bench 2.6e4, start 2e4)")
