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
  # The study is of the model's own rate: the base set's local map at stalls stands in for a
  # map that learns too slowly (on the synthetic rope the lowest rate then ends closest), so
  # it is off here.
  local_rate: 0.0
model:
  kind: linear
axes:
  task: [rolled_towel, peg_in_hole_stretchable]
  model.linear_lr: [0.01, 0.03, 0.1, 0.3, 1.0, 3.0]
