# --quick size of exp4_linear.yaml (seconds; used by tests/test_experiments.py).
base: exp4_linear.yaml
steps: 30
seeds: 2
chunk_size: 2
model: {max_capacity: 30, capacity: 30}
axes:
  task: [synthetic]
  model.kind: [fogpr, linear]
