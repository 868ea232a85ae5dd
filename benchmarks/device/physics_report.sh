#!/usr/bin/env bash
# Run THERE (the GPU machine, repo root) after `. benchmarks/device/setup_device.sh`: the
# closed-loop success report (benchmarks/bench_physics_success.py) on the host cores, one process
# per task in parallel (the C physics runs on the host, the rest on the GPU). A 2-seed x 10-step
# smoke run with the YuMi runs beside them: if it has not finished after SMOKE_S seconds (MJX
# scans froze on some JAX releases), everything restarts with free-floating grippers
# (--no-robot), which $OUT/smoke.txt records.
# Usage: bash benchmarks/device/physics_report.sh OUT_DIR [METHODS...]
set -uo pipefail
OUT=${1:?out dir}; shift
METHODS=${*:-fogpr linear offline}
SMOKE_S=${SMOKE_S:-240}
TASKS="rolled_towel plastic_sheet peg_in_hole_unstretchable peg_in_hole_stretchable towel_folding"
export XLA_PYTHON_CLIENT_PREALLOCATE=false OPENBLAS_NUM_THREADS=1
launch() {
  for t in $TASKS; do
    python3 benchmarks/bench_physics_success.py --tasks "$t" --methods $METHODS "$@" \
      --out "$OUT/physics_$t.json" > "$OUT/log_$t.txt" 2>&1 &
  done
}
launch
timeout "$SMOKE_S" python3 benchmarks/bench_physics_success.py --tasks rolled_towel --methods fogpr \
  --seeds 0-1 --steps 10 --out /tmp/smoke.json > "$OUT/smoke.txt" 2>&1
if [ $? -ne 0 ]; then
  echo "physics_report: the YuMi smoke run did not finish in ${SMOKE_S}s; restarting with --no-robot" | tee -a "$OUT/smoke.txt"
  pkill -f bench_physics_success.py; sleep 2
  launch --no-robot
fi
wait
tail -n 8 "$OUT"/log_*.txt
