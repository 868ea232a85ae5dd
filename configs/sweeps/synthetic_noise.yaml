# Robustness of FO-GPR to observation noise and point dropout (numeric axes: one program).
base: ../synthetic.yaml
name: synthetic_noise
output: {dir: results/synthetic_noise}
axes:
  env.noise_std: [0.0, 0.001, 0.003, 0.01]
  env.dropout_prob: [0.0, 0.1, 0.3]
