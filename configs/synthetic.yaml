# The physics-free synthetic rope (fogpr_jax.sim.synthetic): fast, for development and CI-size
# studies. (The embedded default of `fogpr run`, fogpr_jax/default_config.yaml, is a small sweep on
# peg-in-hole with stretchable fabric, not this scene.)
name: synthetic
task: synthetic
backend: c
steps: 200
seeds: 16
chunk_size: 256
output:
  dir: results/synthetic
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
  goal_scale: 0.05
