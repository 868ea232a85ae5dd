#!/usr/bin/env bash
# Run HERE (the CPU machine, repo root): fetch the cp312 wheels the GPU machine lacks and cut them
# into folders that each fit one device call's 64 MiB working-tree limit (device_carry/ is
# git-ignored). Then carry, per call (benchmarks/device/README.md):
#   call 1: device_carry/base device_carry/w1      (MuJoCo C; warp part 1)
#   call 2: device_carry/base device_carry/w2      (warp part 2)
#   call 3: device_carry/base device_carry/mjx device_carry/w3   (MJX + trimesh; warp part 3)
# and start each command with `bash benchmarks/device/setup_device.sh`.
set -euo pipefail
PY=${PY:-/tmp/venv/bin/python}
D=device_carry
mkdir -p $D/base $D/mjx $D/dl
PLAT="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64"
dl() { $PY -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp $PLAT -d "$1" "${@:2}"; }
# mujoco 4.0.1 = mujoco-core (the C engine + bindings) + mujoco (pure Python); glfw/pyopengl and
# mujoco-studio are only for rendering and viewers, which the benchmarks do not import.
dl $D/base mujoco-core==4.0.1 mujoco==4.0.1
dl $D/mjx mujoco-mjx==3.17.0 trimesh==5.2.5
dl $D/dl warp-lang==1.18.0
W=$(ls $D/dl/warp_lang-1.18.0-*.whl)
sha256sum "$W" | awk '{print $1}' > benchmarks/device/warp_lang-1.18.0.sha256
basename "$W" > benchmarks/device/warp_lang-1.18.0.name
rm -rf $D/w1 $D/w2 $D/w3 && mkdir -p $D/w1 $D/w2 $D/w3
split -b 50M -d -a 1 "$W" $D/dl/warp.part
mv $D/dl/warp.part0 $D/w1/ && mv $D/dl/warp.part1 $D/w2/ && mv $D/dl/warp.part2 $D/w3/
du -sh $D/* ; echo "sha256 $(cat benchmarks/device/warp_lang-1.18.0.sha256)"
