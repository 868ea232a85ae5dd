# Experiment 1 (experiments/exp1_timing.py): time per iteration, FO-GPR vs standard GPR.
# Not a sweep: a benchmark. `modes` are merged over the top level by the script's --quick flag.
scene: rolled_towel     # the features timed in the control cycle (its feedback points)
capacity: 300           # FO-GPR's M (and max_capacity)
sigma_rbf: 0.6
sizes: [100, 200, 300, 500, 700, 1000]   # data points N seen by both models
reps: 15                # warm calls timed per size (the fastest is kept)
modes:
  default: {}
  quick: {scene: synthetic, capacity: 30, sizes: [20, 50], reps: 3}
