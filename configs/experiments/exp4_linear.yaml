# Experiment 4a (experiments/exp4_linear.py): FO-GPR vs the adaptive linear model.
# A sweep config (`fogpr sweep` runs it as is); the _quick.yaml file is the --quick size.
base: ../rolled_towel.yaml
name: exp4_linear
steps: 120
seeds: 4
chunk_size: 4
output: {traces: true, trace_stride: 5}
controller:
  warmup_steps: 10       # the linear model's Jacobian starts at zero: random moves first
  mirror: true           # the rolled towel is redundant (4 from 6); harmless for a linear map
axes:
  task: [rolled_towel, peg_in_hole_stretchable]
  model.kind: [fogpr, linear]
