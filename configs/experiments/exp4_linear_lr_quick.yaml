# --quick size of exp4_linear_lr.yaml (seconds; used by tests/test_experiments.py).
base: exp4_linear_lr.yaml
steps: 30
seeds: 1
chunk_size: 5
axes:
  task: [synthetic]
  model.linear_lr: [0.01, 0.03, 0.1, 0.3, 1.0, 3.0]
