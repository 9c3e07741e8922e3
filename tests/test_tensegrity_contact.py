"""The one-sided contacts of T5 and the Fig. 9 scan (paper §3.3): a contact cannot pull."""

import jax.numpy as jnp
import numpy as np

from jaxtensegrity import control
from jaxtensegrity import experiments as st


def test_contact_cannot_pull_and_is_kelvin_voigt_in_contact():
  d = control.t3_disturbance(0.0).replace(coupling_k=jnp.asarray(1000.0), coupling_c=jnp.asarray(5.0))
  gap = jnp.linspace(-0.01, 0.01, 201)
  for rate in (-0.5, 0.0, 0.5):  # m/s: the surfaces parting fast, at rest, closing
    kv = 1000.0 * gap + 5.0 * rate
    one = control.coupling_force(d.replace(contact=jnp.asarray(1.0)), gap, jnp.full_like(gap, rate))
    both = control.coupling_force(d, gap, jnp.full_like(gap, rate))
    assert float(jnp.min(one)) >= 0.0, f"the contact pulls: {float(jnp.min(one)):.3e} N at rate {rate}"
    np.testing.assert_allclose(np.asarray(both), np.asarray(kv), atol=1e-12, err_msg="the arm's coupling is bilateral")
    deep = np.asarray(kv) > 0.2  # 20 smoothing widths into contact
    np.testing.assert_allclose(np.asarray(one)[deep], np.asarray(kv)[deep], atol=1e-9,
                               err_msg="in contact the force is the Kelvin-Voigt force")


def test_scan_rise_is_fitted_to_the_rigid_peak_and_rigid_t5_peak_grows_with_arm_inertia():
  s = st.scan_setup(1.0)
  assert abs(float(st.rigid_scan_peak(s)) - st.RC_PEAK) < 0.02, "RC's peak is the fitted 4.45 N"
  assert abs(float(st.rigid_scan_peak(st.scan_setup(2.0))) - st.RC_PEAK) < 0.02
  imp = st.impulse_setup()
  light, heavy = (float(st.rigid_peak(imp.replace(arm_mass=jnp.asarray(m)))) for m in (0.5, 20.0))
  assert 0.0 < light < heavy < float(imp.tissue_k * imp.height) * 1.05, (light, heavy)
