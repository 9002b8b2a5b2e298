#!/usr/bin/env bash
# Issue 5's headline on a GPU by the lean path (bench/lean_warp.sh), as call 3 after the two of
# bench/gpu_estimators.sh on the same warm machine: carries .whl-mj (mujoco, mujoco_core, proxsuite)
# and runs `OUT=$OUT bash bench/gpu_lean_rollout.sh`. The closed loop of the paper's setting with
# the kinematic vehicle and the estimators on the card (rollout_warp.json: agent steps/s, each
# block's share, memory per world, batched vs 16 separate worlds), then the numpy backend's
# (rollout_numpy.json) and the shared plumes' (rollout_warp_8x.json). Knob: ROLLOUT_WORLDS.
set -u
OUT=${OUT:-bench/results/gpu}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/lean_env.sh" || exit 3
start_log rollout.log
ROLL=(bench rollout --device cuda --workers '' --steps 20 --warmup 200)
step warp 300 $G "${ROLL[@]}" --drones-per-plume 1 --forward-backend warp --nworld "${ROLLOUT_WORLDS:-16,128,1024}" \
  --compare 16 --json "$OUT/rollout_warp.json"
step numpy 120 $G "${ROLL[@]}" --drones-per-plume 1 --nworld 128 --compare 0 --json "$OUT/rollout_numpy.json"
step shared 120 $G "${ROLL[@]}" --drones-per-plume 8 --forward-backend warp --nworld 16,128 --compare 0 \
  --json "$OUT/rollout_warp_8x.json"
tail -c 6000 "$LOG"
