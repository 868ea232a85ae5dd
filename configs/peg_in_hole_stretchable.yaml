# Peg-in-hole with a stretchable fabric (paper §V-C).
# Default config; numeric keys name fields of the task's params (fogpr_jax.gp.GPParams,
# fogpr_jax.control.ControlParams, the scene's EnvParams). Sweep files in sweeps/ use it as base.
name: peg_in_hole_stretchable
task: peg_in_hole_stretchable
backend: c
steps: 300
seeds: 8
chunk_size: 32
output:
  dir: results/peg_in_hole_stretchable
  traces: true
model:
  kind: fogpr
  max_capacity: 300
  forgetting: max_rowsum
  dtype: float64
  sigma_rbf: 0.6
  sigma_n: 1.0e-3
  capacity: 200
controller:
  eta: 0.1
  max_speed: 0.01
  explore_scale: 0.002
  warmup_steps: 10
env:
  noise_std: 0.0
  dropout_prob: 0.0
