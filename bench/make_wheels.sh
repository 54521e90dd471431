#!/usr/bin/env bash
# Downloads the wheels a device command carries (git-ignored folders), for a fresh checkout:
#   .whl/       what the device image lacks for training and evaluation: MuJoCo, MJX, trimesh,
#               tyro and its two dependencies, tensorboardX (18.2 MB);
#   .whl-peer/  the peer's extra packages for `bench/gpu.sh throughput` (brax, MuJoCo Playground,
#               ml-collections, mediapy, jaxopt; 8.6 MB), carried beside .whl.
# The device runs CPython 3.12 on manylinux x86-64 and has jax, flax, optax, chex, orbax, numpy,
# scipy, tqdm and matplotlib; --no-deps, so every package the image lacks is named here, one
# version each (two versions of one package stop the install). bench/gpu.sh installs every
# carried .whl*/ folder. `bash bench/gpu.sh check .whl .whl-peer` says whether they fit.
# Usage: bash bench/make_wheels.sh   (re-running replaces the folders)
set -euo pipefail
cd "$(dirname "$0")/.."
OURS=(mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 trimesh==5.2.5
  tyro==1.0.17 docstring-parser==0.18.0 typeguard==4.7.0 tensorboardx==2.6.5)
PEER=(playground==0.2.0 brax==0.14.2 ml-collections==1.1.0 mediapy==1.2.7 jaxopt==0.8.5)
download() {  # download DIR SPEC...: the wheels of SPEC... for the device's Python, into DIR
  local dir=$1
  shift
  rm -rf "$dir" && mkdir -p "$dir"
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    --platform manylinux1_x86_64 -d "$dir" "$@"
  echo "$dir: $(du -sb "$dir" | cut -f1) bytes ($(ls "$dir" | wc -l) wheels)"
}
download .whl "${OURS[@]}"
download .whl-peer "${PEER[@]}"
