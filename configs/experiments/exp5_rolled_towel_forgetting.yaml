# Experiment 5 (experiments/exp5_sweeps.py), rolled_towel: the forgetting policies compared (and mirror
# learning on/off) at the default sigma_RBF, eta and a capacity M that fills up within the
# episode. Structural axes: looped, one program each. Full size: configs/sweeps/rolled_towel_forgetting.yaml.
base: ../rolled_towel.yaml
name: exp5_rolled_towel_forgetting
steps: 100
seeds: 2
chunk_size: 4
output: {traces: true, trace_stride: 5}
model: {max_capacity: 50, capacity: 50}
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  controller.mirror: [false, true]
