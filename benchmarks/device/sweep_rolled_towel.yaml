# Issue 7 (d), physics task: the same 27-point grid x 32 seeds x 600 steps on the rolled towel
# (MuJoCo C through mujoco.rollout on the host cores, model and features on the GPU).
base: rolled_towel.yaml
name: gpu_sweep_rolled_towel
steps: 600
seeds: 32
chunk_size: 864
output: {dir: results/gpu_sweep_rolled_towel, traces: false}
axes:
  model.sigma_rbf: [0.3, 0.6, 0.9]
  model.capacity: [100, 200, 300]
  controller.eta: [0.05, 0.1, 0.2]
