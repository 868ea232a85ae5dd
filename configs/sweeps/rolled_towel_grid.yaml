# Success rate and convergence time over sigma_RBF x eta for several capacities M (the paper's parameter study).
base: ../rolled_towel.yaml
name: rolled_towel_grid
output: {dir: results/rolled_towel_grid}
seeds: 8
axes:
  model.sigma_rbf: [0.3, 0.6, 0.9, 1.2]
  controller.eta: [0.05, 0.1, 0.2, 0.4]
  model.capacity: [100, 200, 300]
