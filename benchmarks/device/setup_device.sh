#!/usr/bin/env bash
# Run THERE (the GPU machine, repo root), at the start of every device call; source it
# (`. benchmarks/device/setup_device.sh`) so PYTHONPATH sticks. Idempotent on a warm machine:
# installs the carried wheels into /tmp/site once, collects the carried warp parts in
# /tmp/warp_parts across calls, and unpacks warp once both parts are there and the sha256 matches.
# The image's JAX (0.11, CUDA) is used as is: never carry jax.
D=device_carry
mkdir -p /tmp/site /tmp/warp_parts
if [ ! -d /tmp/site/mujoco ] && ls $D/base/*.whl >/dev/null 2>&1; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site $D/base/*.whl && echo "setup: installed base wheels"
fi
for p in $D/w*/warp_gpu.part*; do [ -f "$p" ] && cp "$p" /tmp/warp_parts/ && echo "setup: have $(basename $p)"; done
if [ ! -d /tmp/site/warp ] && [ -f /tmp/warp_parts/warp_gpu.part0 ] && [ -f /tmp/warp_parts/warp_gpu.part1 ]; then
  cat /tmp/warp_parts/warp_gpu.part0 /tmp/warp_parts/warp_gpu.part1 > /tmp/warp_gpu.tar.xz
  if [ "$(sha256sum /tmp/warp_gpu.tar.xz | awk '{print $1}')" = "$(cat benchmarks/device/warp_gpu.tar.xz.sha256)" ]; then
    python3 -c "import tarfile; tarfile.open('/tmp/warp_gpu.tar.xz').extractall('/tmp/site', filter='fully_trusted')" \
      && echo "setup: unpacked warp-lang"
  else
    echo "setup: warp sha256 MISMATCH; not installed"
  fi
fi
export PYTHONPATH=/tmp/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
python3 -c "import jax, sys; print('setup: python', sys.version.split()[0], 'jax', jax.__version__, jax.devices())"
python3 -c "import mujoco; print('setup: mujoco', mujoco.__version__)" 2>&1 | tail -1
[ -d /tmp/site/warp ] && python3 -c "import warp; print('setup: warp', warp.__version__)" 2>&1 | tail -1
true
