# Experiment 4b (experiments/exp4_linear.py): the linear model's learning rate (numeric axis).
base: ../rolled_towel.yaml
name: exp4_linear_lr
steps: 120
seeds: 2
chunk_size: 10
output: {traces: false}
controller:
  warmup_steps: 10
  mirror: true
model:
  kind: linear
axes:
  task: [rolled_towel, peg_in_hole_stretchable]
  model.linear_lr: [0.01, 0.03, 0.1, 0.3, 1.0, 3.0]
