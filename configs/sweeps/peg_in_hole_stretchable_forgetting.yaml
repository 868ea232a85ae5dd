# Forgetting policies and model kinds compared at the default sigma_RBF, eta (looped axes).
base: ../peg_in_hole_stretchable.yaml
name: peg_in_hole_stretchable_forgetting
output: {dir: results/peg_in_hole_stretchable_forgetting}
seeds: 16
axes:
  model.forgetting: [max_rowsum, oldest, min_contribution]
  model.kind: [fogpr, standard_gpr, linear]
  model.capacity: [100, 200, 300]
