# --quick size of exp5_rolled_towel_grid.yaml (seconds; used by tests/test_experiments.py).
base: exp5_rolled_towel_grid.yaml
robot: false        # free-floating grippers keep the test-sized run cheap (the full size has the YuMi)
steps: 30
seeds: 1
chunk_size: 8
model: {max_capacity: 20}
axes:
  model.sigma_rbf: [0.3, 0.6]
  controller.eta: [0.1, 0.2]
  model.capacity: [10, 20]
