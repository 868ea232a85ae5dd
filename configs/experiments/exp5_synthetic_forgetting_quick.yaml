# --quick size of exp5_synthetic_forgetting.yaml (seconds; used by tests/test_experiments.py).
base: exp5_synthetic_forgetting.yaml
steps: 30
seeds: 1
chunk_size: 1
model: {max_capacity: 10, capacity: 10}
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  controller.mirror: [false]
