# The joint paper's networks on simulator data: pose map z = g(R), then compensator h(L, F_t, F^); orbax checkpoints.
import jax
from jaxtensegrity import params
from tendonsim.learn import checkpoint, tensegrity as learn_tensegrity

jax.config.update("jax_enable_x64", True)
p, small = params.design(), learn_tensegrity.TrainSettings(layers=2, hidden=32, epochs=40)  # the paper's: TrainSettings.paper()
pose_map, r1 = learn_tensegrity.train_pose_map(p, 0, small, data=learn_tensegrity.pose_dataset(p, 0, n=256))
loads = learn_tensegrity.load_dataset(p, p, pose_map, 0, repeats=1, tensions=(3.0, 8.0))
compensator, r2 = learn_tensegrity.train_compensator(p, p, pose_map, 0, small, data=loads)
for name, net in (("pose_map", pose_map), ("compensator", compensator)):
  checkpoint.save(f"models/{name}", small.epochs, net, net.config)  # learn.checkpoint.restore reads it back
print(f"pose map: {1e3 * r1['held_out_rmse_3d_m']:.2f} mm RMS held out; compensator: force error "
      f"{r2['eq3_force_error_rms_N']:.2f} N (Eq. 3 alone) -> {r2['eq4_force_error_rms_N']:.2f} N (Eq. 4)")
