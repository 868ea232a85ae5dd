#!/usr/bin/env bash
# Run THERE (the GPU machine, repo root): tuning trials of benchmarks/bench_physics_success.py
# on the host cores, one single-threaded process per case, all at once (the C physics runs on
# the host; JAX on its CPU backend). A 1-seed x 5-step YuMi smoke run goes first: if it does not
# finish in 150 s (MJX scans froze on some JAX releases) every case runs with --no-robot, which
# $OUT/smoke.txt records.
# Usage: CASE_S=400 bash benchmarks/device/tune_cases.sh CASES OUT_DIR SEEDS
#   CASES: one case per line, "NAME TASK [KEY=VALUE ...]" (each KEY=VALUE becomes --set KEY=VALUE),
#   e.g. "P1 peg_in_hole_stretchable model.mean_damping=0.1"; writes OUT_DIR/NAME.json and .log.
#   A "seeds=A-B" token on a line runs that case on those seeds instead of SEEDS, a "method=M"
#   token with method M (fogpr, the default; linear, offline, standard_gpr).
#   SEEDS: tuning seeds only (0-99), e.g. 0-7: 8 seeds x 300 steps x two conditions take ~250 s
#   per process on an H200 host's cores with 16 processes at once.
# A call brings back at most 8 files: tar the JSON into one (see benchmarks/device/README.md).
set -uo pipefail
CASES=${1:?cases file}; OUT=${2:?out dir}; SEEDS=${3:?seeds, e.g. 0-7}
. benchmarks/device/setup_device.sh > /dev/null 2>&1
export JAX_PLATFORMS=cpu OPENBLAS_NUM_THREADS=1
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
EXTRA=""
if ! timeout 150 python3 benchmarks/bench_physics_success.py --tasks peg_in_hole_stretchable \
    --methods fogpr --seeds 0-0 --steps 5 --out /tmp/smoke.json > "$OUT/smoke.txt" 2>&1; then
  EXTRA="--no-robot"; echo "tune_cases: the YuMi smoke run failed; every case runs with --no-robot" | tee -a "$OUT/smoke.txt"
fi
while read -r name task rest; do
  [ -z "${name:-}" ] && continue
  args=(); seeds=$SEEDS; method=fogpr
  for kv in $rest; do
    case $kv in seeds=*) seeds=${kv#seeds=} ;; method=*) method=${kv#method=} ;; *) args+=(--set "$kv") ;; esac
  done
  timeout "${CASE_S:-400}" python3 benchmarks/bench_physics_success.py --tasks "$task" --methods "$method" \
    --seeds "$seeds" $EXTRA "${args[@]}" --out "$OUT/$name.json" > "$OUT/$name.log" 2>&1 &
done < "$CASES"
wait
for f in "$OUT"/*.log; do grep -hE " (fogpr|linear|offline|standard_gpr) +(clean|noisy) " "$f" | sed "s/^/$(basename "$f" .log) /"; done
