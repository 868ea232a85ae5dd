# Experiment 5 (experiments/exp5_sweeps.py), peg_in_hole_stretchable: the forgetting policies compared (and mirror
# learning on/off) at the default sigma_RBF, eta and a capacity M that fills up within the
# episode. Structural axes: looped, one program each. Full size: configs/sweeps/peg_in_hole_stretchable_forgetting.yaml.
base: ../peg_in_hole_stretchable.yaml
name: exp5_peg_in_hole_stretchable_forgetting
steps: 100
seeds: 2
chunk_size: 4
output: {traces: true, trace_stride: 5}
model: {max_capacity: 50, capacity: 50}
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  controller.mirror: [false, true]
