# Rolled towel: two grippers bend a rolled towel to a goal shape (paper §V-B).
# Everything numeric comes from base.yaml (the one parameter set of all five tasks); this file
# names only what is the task's. Numeric keys name fields of fogpr_jax.gp.GPParams,
# fogpr_jax.control.ControlParams, fogpr_jax.features.TrackerParams and the scene's EnvParams.
base: base.yaml
name: rolled_towel
task: rolled_towel
output:
  dir: results/rolled_towel
