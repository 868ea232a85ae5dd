#!/usr/bin/env bash
# Run HERE (the CPU machine, repo root): fetch the cp312 wheels the GPU machine lacks and cut them
# into folders that each fit one device call's 64 MiB working-tree limit (device_carry/ is
# git-ignored). Then carry, per call (benchmarks/device/README.md):
#   call 1: device_carry/base device_carry/wa   (MuJoCo C + MJX + trimesh, 17 MB; warp part a)
#   call 2: device_carry/base device_carry/wb   (warp part b: warp is installed at this call)
#   call 3: device_carry/base                   (--parts warp; on the same warm machine)
# and start each command with `. benchmarks/device/setup_device.sh`.
#
# The C-backend scenes need MJX too (the YuMi's differential IK runs in JAX), so base holds it.
# warp-lang's wheel is 149 MB (deflate); repacked as tar.xz without warp-clang.so (Warp's CPU
# backend, unused on a GPU), its examples and its tests it is ~80 MB: two parts, two calls.
set -euo pipefail
PY=${PY:-.venv/bin/python}
D=device_carry
mkdir -p $D/base $D/dl
PLAT="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64"
dl() { $PY -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp $PLAT -d "$1" "${@:2}"; }
# mujoco 4.0.1 = mujoco-core (the C engine + bindings) + mujoco (pure Python); glfw/pyopengl and
# mujoco-studio are only for rendering and viewers, which the benchmarks do not import.
dl $D/base mujoco-core==4.0.1 mujoco==4.0.1 mujoco-mjx==3.17.0 trimesh==5.2.5
dl $D/dl warp-lang==1.18.0
W=$(ls $D/dl/warp_lang-1.18.0-*.whl)
X=$D/dl/unz
rm -rf $X && mkdir -p $X && (cd $X && unzip -q "../$(basename "$W")")
tar -C $X -cf - --exclude='warp/examples' --exclude='warp/tests' --exclude='warp/bin/warp-clang.so' \
  warp warp_lang-1.18.0.dist-info | xz -9 -T2 > $D/dl/warp_gpu.tar.xz
sha256sum $D/dl/warp_gpu.tar.xz | awk '{print $1}' > benchmarks/device/warp_gpu.tar.xz.sha256
rm -rf $D/wa $D/wb && mkdir -p $D/wa $D/wb
half=$(( ($(stat -c %s $D/dl/warp_gpu.tar.xz) + 1) / 2 ))
split -b $half -d -a 1 $D/dl/warp_gpu.tar.xz $D/dl/warp_gpu.part
mv $D/dl/warp_gpu.part0 $D/wa/ && mv $D/dl/warp_gpu.part1 $D/wb/
rm -rf $X
du -sh $D/base $D/wa $D/wb; echo "sha256 $(cat benchmarks/device/warp_gpu.tar.xz.sha256)"
