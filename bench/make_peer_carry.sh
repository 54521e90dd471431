#!/usr/bin/env bash
# Builds .whl-peer/ (git-ignored), the one folder to carry for a device run that includes the peer
# (bench/gpu_peer_ppo.sh, bench/gpu_env.sh, bench/gpu_train_peer.sh): our wheels from .whl/ less
# mujoco-studio(-wasm), pyopengl, glfw and websockets (no run imports them: mujoco imports its
# renderers only if present), and the peer's from $PEER_WHEELS (default runs/peer-whl: brax,
# playground, ml-collections, mediapy, jaxopt). Hard links, so no disk is spent. With the working
# tree the carry must stay under 64 MiB; the script prints both sizes.
set -euo pipefail
PEER_WHEELS=${PEER_WHEELS:-runs/peer-whl}
rm -rf .whl-peer && mkdir .whl-peer
for w in .whl/*.whl "$PEER_WHEELS"/*.whl; do
  case "$(basename "$w")" in
    mujoco_studio*|pyopengl*|glfw*|websockets*) ;;
    *) ln "$w" .whl-peer/ ;;
  esac
done
echo "carry .whl-peer: $(du -sb .whl-peer | cut -f1) bytes; tracked tree: $(git ls-files -z |
  xargs -0 du -cb | tail -1 | cut -f1) bytes (limit 67108864 together)"
