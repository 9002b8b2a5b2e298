#!/usr/bin/env bash
# Warp first, for GPU calls that need no dm_control or MuJoCo Warp: joins the warp wheel
# that ../shared/hooks/device-wheels split over .whl1-4, drops its examples and tests, and packs it
# with xz into two parts under 64 MiB with the working tree: .whl5 (first call) and .whl-all (second,
# bench/gpu_estimators.sh: the estimators' and the plume's benchmarks and device tests). A third
# call carries .whl-mj, the mujoco, mujoco_core, proxsuite and gymnasium wheels, for the closed
# loop with the kinematic vehicle (bench/gpu_lean_rollout.sh). The folders are in .git/info/exclude.
set -eu
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
cat .whl1/warp.part.* .whl2/warp.part.* .whl3/warp.part.* .whl4/warp.part.* > "$tmp/warp.whl"
mkdir "$tmp/site" && (cd "$tmp/site" && unzip -q ../warp.whl && rm -rf warp/examples warp/tests)
(cd "$tmp/site" && tar cf - warp warp_lang-*.dist-info) | xz -T2 -6 > "$tmp/warp.tar.xz"
mkdir -p .whl5 .whl-all && rm -f .whl5/warp.xz.* .whl-all/warp.xz.*
split -b 52000000 -d "$tmp/warp.tar.xz" "$tmp/warp.xz."
mv "$tmp/warp.xz.00" .whl5/ && mv "$tmp/warp.xz.01" .whl-all/
rm -rf .whl-mj && mkdir .whl-mj && cp .whl1/mujoco_core-*.whl .whl3/mujoco-*.whl .whl4/proxsuite-*.whl .whl3/gymnasium-*.whl \
  .whl3/cloudpickle-*.whl .whl3/farama_notifications-*.whl .whl-mj/
rm -rf "$tmp"
ls -la .whl5 .whl-all .whl-mj
