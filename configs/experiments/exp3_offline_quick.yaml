# --quick size of exp3_offline.yaml (seconds; used by tests/test_experiments.py).
base: exp3_offline.yaml
task: synthetic
steps: 40
seeds: 2
chunk_size: 2
model: {max_capacity: 40, capacity: 40, learn_until: 10}
controller: {mirror: false}
