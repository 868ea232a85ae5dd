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
  # The paper moved the robot by hand at the start to give FO-GPR enough data. Here a scripted
  # demonstration guides the grippers 80 % of the way along the goal fold's own motion over 30
  # steps (a person starting the fold they want); the controller learns from those moves, then
  # finishes the fold and holds it. Tuning seeds 8-39, k/32 clean/noisy: 19/22; the
  # demonstration alone (the controller then still; seeds 8-23) 0/16 and 0/16, leaving 0.65 of
  # the error. Less of the way did worse (with the row behind as feedback, seeds 8-23: half
  # the way 5/4, 70 % 6/7; half a fold in its own random direction, the earlier setting, 2/2;
  # benchmarks/results/towel_fold_tuning.json).
  demo_steps: 30
  demo_scale: 0.8
  demo_goal: 1.0
