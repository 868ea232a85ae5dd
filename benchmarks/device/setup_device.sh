#!/usr/bin/env bash
# Run THERE (the GPU machine, repo root), at the start of every device call; source it
# (`. benchmarks/device/setup_device.sh`) so PYTHONPATH sticks. Idempotent on a warm machine:
# installs the carried wheels into /tmp/site once, collects carried warp-lang parts in
# /tmp/warp_parts across calls, and installs warp once all parts are there and the sha256 matches.
# The image's JAX (0.11, CUDA) is used as is: never carry jax.
D=device_carry
mkdir -p /tmp/site /tmp/warp_parts
for sub in base mjx; do
  if ls $D/$sub/*.whl >/dev/null 2>&1; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/site $D/$sub/*.whl && echo "setup: installed $sub wheels"
  fi
done
for p in $D/w*/warp.part*; do [ -f "$p" ] && cp "$p" /tmp/warp_parts/ && echo "setup: have $(basename $p)"; done
WNAME=$(cat benchmarks/device/warp_lang-1.18.0.name)
if [ ! -d /tmp/site/warp ] && [ -f /tmp/warp_parts/warp.part0 ] && [ -f /tmp/warp_parts/warp.part1 ] && [ -f /tmp/warp_parts/warp.part2 ]; then
  cat /tmp/warp_parts/warp.part0 /tmp/warp_parts/warp.part1 /tmp/warp_parts/warp.part2 > /tmp/$WNAME
  if [ "$(sha256sum /tmp/$WNAME | awk '{print $1}')" = "$(cat benchmarks/device/warp_lang-1.18.0.sha256)" ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site /tmp/$WNAME \
      && echo "setup: installed warp-lang"
  else
    echo "setup: warp-lang sha256 MISMATCH; not installed"
  fi
fi
export PYTHONPATH=/tmp/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
python3 -c "import jax, sys; print('setup: python', sys.version.split()[0], 'jax', jax.__version__, jax.devices())"
python3 -c "import mujoco; print('setup: mujoco', mujoco.__version__)" 2>&1 | tail -1
