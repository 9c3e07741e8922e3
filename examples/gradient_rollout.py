# d(sway after 50 ms)/d(spring stiffness) by reverse mode through an MJX rollout, against a central difference.
import jax
import jax.numpy as jnp
from jaxtensegrity import model, params, statics

jax.config.update("jax_enable_x64", True)
p = params.design().replace(mu_sheath=jnp.zeros(3), mu_hole=jnp.zeros(3))  # friction off: stick-slip is rough
m, eq = model.put_model(p), jax.jit(statics.pretension)(p, 3.0)  # MJX model; equilibrium at 3 N a tendon
ctrls = eq.motor_pos + jnp.tile(jnp.array([0.002, -0.002, 0.0]), (100, 1))  # motor 1 pulls 2 mm, motor 2 gives 2
def sway(scale):  # x of the distal frame (m) after 100 steps of 0.5 ms, the modulator springs scaled by `scale`
  q = p.replace(spring_k=scale * p.spring_k)
  return model.rollout(q, m, model.make_data(q, m, eq.B_o, eq.rotvec, eq.motor_pos), ctrls)[0].qpos[0]
vg = jax.jit(jax.value_and_grad(sway))  # one compiled program for the gradient and the central difference
(x, g), fd = vg(1.0), (vg(1.0001)[0] - vg(0.9999)[0]) / 2e-4
print(f"sway {1e3 * x:.4f} mm; d sway / d scale: autodiff {g:.6e} m, central difference {fd:.6e} m")
