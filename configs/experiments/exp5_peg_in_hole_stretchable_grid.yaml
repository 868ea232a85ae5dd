# Experiment 5 (experiments/exp5_sweeps.py), peg_in_hole_stretchable: success and convergence time over
# sigma_RBF x eta for several M, sized for a shared 2-core CPU (the full-size study is
# configs/sweeps/peg_in_hole_stretchable_grid.yaml). Numeric axes: one compiled program, vmapped.
base: ../peg_in_hole_stretchable.yaml
name: exp5_peg_in_hole_stretchable_grid
steps: 100
seeds: 2
chunk_size: 36
output: {traces: true, trace_stride: 5}
model: {max_capacity: 200}
controller: {mirror: true}
axes:
  model.sigma_rbf: [0.3, 0.6, 1.2]
  controller.eta: [0.05, 0.1, 0.2]
  model.capacity: [50, 200]
