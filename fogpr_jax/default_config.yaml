# The embedded default: `fogpr run` with no CONFIG. A small sweep of the physics-free synthetic
# rope task (seconds on a laptop CPU); configs/synthetic.yaml is the same task at full size.
name: quickstart
task: synthetic
backend: c
steps: 60
seeds: 4
chunk_size: 64
output:
  dir: results/quickstart
model:
  kind: fogpr
  max_capacity: 100
  forgetting: max_rowsum
controller:
  eta: 0.1
axes:
  model.sigma_rbf: [0.3, 0.6]
  controller.eta: [0.05, 0.1]
