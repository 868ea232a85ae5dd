# Peg-in-hole with a stretchable fabric (paper §V-C).
# Everything numeric comes from base.yaml (the one parameter set of all five tasks); this file
# names only what is the task's. Numeric keys name fields of fogpr_jax.gp.GPParams,
# fogpr_jax.control.ControlParams, fogpr_jax.features.TrackerParams and the scene's EnvParams.
base: base.yaml
name: peg_in_hole_stretchable
task: peg_in_hole_stretchable
output:
  dir: results/peg_in_hole_stretchable
