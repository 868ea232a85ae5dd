# Issue 7 (d): the 27-point grid (3 sigma_RBF x 3 M x 3 eta) x 32 seeds x 600 steps on the
# synthetic rope, all numeric axes vmapped: one structural combo, one chunk of 864 rollouts.
base: synthetic.yaml
name: gpu_sweep_synthetic
steps: 600
seeds: 32
chunk_size: 864
output: {dir: results/gpu_sweep_synthetic, traces: false}
axes:
  model.sigma_rbf: [0.3, 0.6, 0.9]
  model.capacity: [100, 200, 300]
  controller.eta: [0.05, 0.1, 0.2]
