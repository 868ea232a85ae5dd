# The embedded default: what `fogpr run` runs with no CONFIG. A small sweep of the paper's
# peg-in-hole task with stretchable fabric (MuJoCo flex, C backend, no robot): sigma_RBF x eta,
# 4 seeds, 100 control steps, into results/quickstart (about 1 min on a shared 2-core CPU, most
# of it compiling). configs/peg_in_hole_stretchable.yaml is the same task at full size, with the
# YuMi; configs/synthetic.yaml is the physics-free rope.
name: quickstart
task: peg_in_hole_stretchable
backend: c
steps: 100
seeds: 4
chunk_size: 16
output:
  dir: results/quickstart
model:
  kind: fogpr
  max_capacity: 100
  forgetting: max_rowsum
  sigma_n: 0.1          # the physics' residual lag makes (dx, dp) pairs noisy (see the task config)
  capacity: 100
controller:
  eta: 0.2
  explore_scale: 5.0e-4
  warmup_steps: 10
  mirror: true
axes:
  model.sigma_rbf: [0.3, 0.6]
  controller.eta: [0.1, 0.2]
