# Experiment 2 (experiments/exp2_forgetting.py): selective forgetting, FO-GPR vs standard GPR.
# `modes` are merged over the top level by the script's --quick flag.
task: synthetic          # physics-free rope, 6-D features from 6-D grippers
steps: 700               # entries in total (standard GPR keeps them all)
random_steps: 450        # the first entries come from a random controller
random_scale: 0.005      # its std per coordinate (metres)
capacity: 300            # FO-GPR's M
forgetting: max_rowsum
sigma_rbf: 0.6
eta: 0.1
sample: false            # the command is the predictive mean (the model's output)
mirror: false
tracker: 0               # exact points straight to the features (1: through the point tracker)
seeds: 3
tail: 50                 # steps at the end averaged for the final command norm
env_overrides: {}
modes:
  default: {}
  quick: {steps: 260, random_steps: 40, capacity: 30, seeds: 2, tail: 10}
