# The one parameter set shared by the paper's five physics tasks (configs/<task>.yaml inherit
# it with `base: base.yaml` and set only what is the task's: scene, tolerance, demonstration).
# Tuned on seeds 0-99 only; benchmarks/bench_physics_success.py reports it on seeds 1000-1031.
# Units: metres for gripper motion and point noise, control steps (frames) for times.
backend: c
# The YuMi in the loop (differential IK decides what the grippers reach), as in the paper.
robot: true
steps: 300
seeds: 8
chunk_size: 32
output:
  traces: true
model:
  kind: fogpr
  max_capacity: 300
  forgetting: max_rowsum
  dtype: float64
  sigma_rbf: 0.6
  # sigma_n (dp_scale units): the pairs (dx_t, dp_{t-1}) are noisy at the 10 % level of a step
  # from the physics' lag; 1 mm of point noise adds ~0.1-0.3 of a step after the tracker.
  # 1e-3 (the paper's) interpolates that noise and drifts off.
  sigma_n: 0.1
  capacity: 300
  # sigma_rbf and sigma_n learned online from the stored points' evidence every 10 accepted
  # updates (fogpr_jax.gp.hyper), starting from the values above: sigma_n then follows the
  # sensing noise (peg-in-hole stretchable, 1 mm noise + 10 % dropout, seeds 1000-1015:
  # 1/16 -> 9/16; clean 11/16 -> 12/16). Bounds: GPParams defaults.
  hyper_every: 10
  # Normalised (NLMS) steps: bounded for 0 < rate < 2 at any feature size (fogpr_jax.gp.mean).
  # 0.3, the linear baseline's rate (was 0.5): over the 160 tuning seeds per condition of the
  # five tasks, k clean/noisy 130/138 against 121/140; the clean plastic sheet 40/48 against
  # 35/48 (seeds 0-47). 0.2 on the sheet 0-23: 18/24 clean (0.3: 19/24);
  # benchmarks/results/mean_lr_tuning.json.
  mean_lr: 0.3
  # The mean fitted forward (dx on dp: the command is exact, the feature change noisy) and
  # inverted with this damping (fogpr_jax.gp.mean; 0: dp fitted on dx, attenuated by the noise).
  # Tuning seeds 0-47 (benchmarks/results/mean_damping_tuning.json): 0.1 against 0, summed over
  # the four non-folding tasks, +7 clean and +11 noisy successes (peg-in-hole stretchable
  # +6 / +7); 0.03, 0.3 and 1 no better.
  mean_damping: 0.1
  # The forward step's regulariser eps_F (squared command units; fogpr_jax.gp.mean.forward_step):
  # 1, the inverse fit's. 0.1 (a faster forward model) cured towel folding's overshoot after its
  # demonstration on the seeds traced, but lost 11 clean and 4 noisy successes over 144 tuning
  # seeds of four tasks (benchmarks/results/forward_eps_tuning.json).
  forward_eps: 1.0
  # Linear baseline (model.kind: linear): the best single rate over the tasks, normalised.
  normalized: true
  linear_lr: 0.3
  linear_eps: 1.0
controller:
  # Gain 0.3 (was 0.2): on the tuning seeds 0-7 noisy peg-in-hole stretchable 1/8 -> 3/8, plastic
  # sheet clean 2/8 -> 3/8 (median final/initial error 0.17 -> 0.06), rolled towel noisy 7/8 both.
  eta: 0.3
  max_speed: 0.01
  # Exploration noise below the 5 mm tolerance at the goal (steady-state std
  # ~ explore_scale*sqrt(var*dim_y)/sqrt(1-(1-eta)^2)). 2e-3 helped the clean plastic sheet
  # (tuning seeds 0-47: 39/46 against 35/46) and cost towel folding (8-71: 35/49 against
  # 40/47); over all five tasks' tuning seeds no gain
  # (benchmarks/results/explore_scale_tuning.json).
  explore_scale: 5.0e-4
  warmup_steps: 10
  warmup_scale: 0.005
  dx_scale: 0.005
  dp_scale: 0.01
  # Trust region (queries no longer than max_query x the RMS norm of the stored inputs): off.
  # At 3.0, tuning seeds 16-31 of the four non-folding tasks: no gain beyond the seed spread
  # (benchmarks/results/stall_explore_tuning.json).
  max_query: 0.0
  # A pair spans steps until the commands add up to 3 mm (one-step pairs near the goal are
  # the size of the sensing noise), at most max_learn_span steps.
  min_learn_step: 3.0e-3
  # 30 (was 10): a slow drift under small commands (0.1-0.3 mm per step near the goal) is then
  # learned instead of dropped. Tuning seeds 0-31, k/32 clean/noisy against 10: rolled towel
  # 29/27 (29/27), plastic sheet 22/18 (21/17), peg-in-hole unstretchable 27/28 (25/24),
  # stretchable 27/27 (26/28); benchmarks/results/learn_span_tuning.json.
  max_learn_span: 30
  demo_steps: 0
  demo_scale: 0.5
  demo_goal: 0.0
  # Adaptive gain: eta is raised by up to max_boost where a step's command does less than it
  # asked of the features (an inverse model fitted to noisy feature changes is attenuated);
  # tapers back to 1 where the commands do little or the wrong thing. Tuning seeds 0-7:
  # peg-in-hole unstretchable, 1 mm noise 3/8 -> 7/8; rolled towel noisy 8/8.
  gain_adapt: 0.1
  max_boost: 3.0
  # Stall exploration (fogpr_jax.control.servo): extra exploration, up to this std (m per
  # coordinate), where the commands achieve less than 1/max_boost of what they ask however
  # confident the model (counted in n_stall_explore). At 3e-3, tuning seeds 0-47 (rolled
  # towel, stretchable peg: 16-47), the four non-folding tasks, k/160 clean/noisy: 143/151
  # against 131/143 with it off; on the report seeds every method gains in sum (README;
  # benchmarks/results/stall_explore_tuning.json, physics_success_base.json).
  stall_explore: 3.0e-3
  # ... faded by min(1, |query|)^stall_fade toward the goal (1: in proportion to the query).
  # 2 (dying out faster near the goal, where the sheet's commands random-walk): the same
  # tuning seeds, k/160 clean/noisy, 145/145 against 143/151.
  stall_fade: 1.0
  # Local map (fogpr_jax.control.servo): at the same stall the command's mean moves, with the
  # same weight, toward the damped inverse of a fast NLMS forward map of the last steps'
  # commands and responses (counted in n_local). At 0.1, tuning seeds (sheet 0-47, pegs 0-15
  # and 16-31, rolled towel 16-31, towel folding 8-71; 8-seed batches), k/160 clean/noisy:
  # 135/141 against 132/136 with it off (benchmarks/results/local_map_tuning.json).
  local_rate: 0.1
  local_damping: 0.1
  # Learn only between frames with this fraction of the points measured (0: from estimates
  # too). Tried at 0.9: peg-in-hole unstretchable noisy 1/8 (fewer pairs, no better ones).
  min_seen: 0.0
  # Learn each move's mirror (-dx, -dp) too: removes the null-space drift where features are
  # fewer than gripper coordinates, and the lag offset at the goal (fogpr_jax.control.servo).
  mirror: true
  # The model sees the state beside the feature change (a local map; fogpr_jax.control.servo).
  # Tuning seeds 0-15: the plastic sheet gains a little (7/16, 5/16 -> 7/16, 8/16 at
  # state_scale 3), the pegs lose under noise at every state_scale tried (3, 10, 30): off.
  state_input: false
  state_scale: 10.0
tracker:
  enabled: 1.0
  # The camera's noise (m per coordinate) and how fast a point's velocity changes (m/frame^2).
  meas_std: 1.0e-3
  # Large enough not to lag behind commanded moves (a step can change a point's velocity by
  # millimetres per frame); the filter's main job here is holding lost points.
  accel_std: 5.0e-3
  init_vel_std: 1.0e-2
  # Lost points follow their seen neighbours' motion for up to 30 frames, then their features
  # are invalid and the controller waits (zero command: the quasi-static object stays put).
  # With 10 frames a 25-point centroid was invalid on ~25 % of the steps under 10 % dropout in
  # bursts of 5 (one of 25 points is then always near its limit); 30: plastic sheet noisy,
  # seeds 0-7, invalid steps 317 -> 43, median final/initial error 0.29 -> 0.15.
  max_age: 30
  lost_velocity: 0.0
  neighbour_motion: 1.0
  # A lost point moves as the commands predict (per-point gains learned while it is seen), not
  # with its neighbours: with two hole points 15 cm apart the neighbour is no guide. Tuning
  # seeds 0-7, peg-in-hole unstretchable noisy, with the adaptive gain: 3/8 -> 7/8.
  lost_command: 1.0
  command_model: 0.0
env:
  noise_std: 0.0
  dropout_prob: 0.0
  dropout_burst: 5.0
