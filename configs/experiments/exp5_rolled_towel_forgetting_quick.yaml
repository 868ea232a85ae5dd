# --quick size of exp5_rolled_towel_forgetting.yaml (seconds; used by tests/test_experiments.py).
base: exp5_rolled_towel_forgetting.yaml
robot: false        # free-floating grippers keep the test-sized run cheap (the full size has the YuMi)
steps: 30
seeds: 1
chunk_size: 1
model: {max_capacity: 10, capacity: 10}
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  controller.mirror: [false]
