# Plastic sheet: two grippers shape a stiff sheet (paper §V-B).
# Default config; numeric keys name fields of the task's params (fogpr_jax.gp.GPParams,
# fogpr_jax.control.ControlParams, the scene's EnvParams). Sweep files in sweeps/ use it as base.
name: plastic_sheet
task: plastic_sheet
backend: c
steps: 300
seeds: 8
chunk_size: 32
output:
  dir: results/plastic_sheet
  traces: true
model:
  kind: fogpr
  max_capacity: 300
  forgetting: max_rowsum
  dtype: float64
  sigma_rbf: 0.6
  # sigma_n: the physics' lag and residual motion make the pairs (dx_t, dp_{t-1}) noisy at
  # the 10 % level of a step (dp_scale units); 1e-3 interpolates that noise and drifts off.
  sigma_n: 0.1
  capacity: 200
controller:
  # eta 0.2: the query eta*(x_goal - x) stays within the feature steps the data holds.
  eta: 0.2
  max_speed: 0.01
  # explore_scale: the exploration noise must stay below the 5 mm tolerance at the goal
  # (steady-state std ~ explore_scale*sqrt(var*dim_y)/sqrt(1-(1-eta)^2)); 2e-3 never settles.
  explore_scale: 5.0e-4
  warmup_steps: 10
  # 4 features from 6 gripper coordinates: learn each move's mirror (servo.py).
  mirror: true
env:
  noise_std: 0.0
  dropout_prob: 0.0
