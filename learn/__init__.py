"""learn: the joint paper's two networks and the closed-loop studies that need them.

  nets, train, checkpoint - the MLP pytree, its training loop, atomic resumable orbax checkpoints
  tensegrity              - the pose map and compensator: their simulator data and training (paper §2.2-2.3)
  setup                   - the closed loop's `ControlSetup` with its networks, trained or restored
  supervised              - `tendonsim train` of one network with resumable checkpoints
  end_to_end              - fine-tuning the compensator through the closed loop (`jax.grad` through MJX)
  control_figures         - the paper's T3-T5 figures
  evaluation              - `tendonsim evaluate` of the joint: its networks, then the controllers
"""
