# Experiment 3 (experiments/exp3_offline.py): online vs offline GPR on the rolled towel.
# A sweep config: `fogpr sweep configs/experiments/exp3_offline.yaml` runs it as is;
# exp3_offline_quick.yaml is the --quick size.
base: ../rolled_towel.yaml
name: exp3_offline
steps: 150
seeds: 6
chunk_size: 6
output: {traces: true, trace_stride: 5}
model:
  kind: fogpr
  learn_until: 60        # the offline model freezes after this many accepted updates
controller:
  mirror: true           # 4 features from 6 gripper coordinates: learn (-dx, -dp) too
axes:
  model.kind: [fogpr, offline_gpr]
  # with the shared controller's local map at stalls (the shipped 0.1, which keeps adapting online
  # whatever the model does) and without it (the learned model alone)
  controller.local_rate: [0.1, 0.0]
