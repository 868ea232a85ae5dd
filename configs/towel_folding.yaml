# Towel folding: two grippers fold a towel lying on a table (paper §V-D).
# Everything numeric comes from base.yaml (the one parameter set of all five tasks); this file
# names only what is the task's. Numeric keys name fields of fogpr_jax.gp.GPParams,
# fogpr_jax.control.ControlParams, fogpr_jax.features.TrackerParams and the scene's EnvParams.
base: base.yaml
name: towel_folding
task: towel_folding
output:
  dir: results/towel_folding
controller:
  # The paper moved the robot by hand at the start to give FO-GPR enough data: a scripted
  # demonstration toward a fold (half the size of a goal fold, own random direction) first.
  demo_steps: 30
  demo_scale: 0.5
