# Forgetting policies and model kinds compared at the default sigma_RBF, eta (looped axes).
base: ../synthetic.yaml
name: synthetic_forgetting
output: {dir: results/synthetic_forgetting}
seeds: 16
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  model.kind: [fogpr, standard_gpr, linear]
  model.capacity: [100, 200, 300]
