#!/usr/bin/env bash
# Issue 5's headline on a GPU by the lean path (bench/lean_warp.sh), after the two calls of
# bench/gpu_estimators.sh on the same warm machine: carries .whl-mj (mujoco, mujoco_core, proxsuite,
# gymnasium and its two dependencies) and runs `OUT=$OUT bash bench/gpu_lean_rollout.sh`.
# Steps (STEPS, a space list, default all, in this order):
#   warp     the closed loop of the paper's setting, kinematic vehicle, estimators on the card
#            (rollout_warp.json: agent steps/s, each block's share, memory per world, batched vs 16
#            separate worlds); knobs ROLLOUT_WORLDS, COMPARE (separate worlds, 0: none)
#   hotspots the same at HOTSPOT_WORLDS (default 1 024) worlds under cProfile: the host's 40
#            costliest functions (rollout_warp_hotspots.json)
#   shared   the same with 8 drones per plume world at SHARED_WORLDS (default 16,128) plume worlds
#            (rollout_warp_8x.json)
#   workers  the vector env's plume worlds (WORLDS, default 1024, each WORKERS_DPP drones, default 1)
#            over WORKERS processes (rollout_workers.json)
#   mtests   the CUDA Mission tests (the plume's step overlapped changes nothing)
#   overlap  the paper's setting at ROLLOUT_WORLDS (default 1024) profiled, then unprofiled with the
#            plume's step overlapped and not (OVERLAP_WORLDS, default 1024), and batched vs 16
#            separate worlds (rollout_overlap$TAG.json)
set -u
OUT=${OUT:-bench/results/gpu}
STEPS=${STEPS:-warp hotspots shared workers}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/lean_env.sh" || exit 3
start_log rollout.log
# ROLL_EXTRA: more rollout options for every step (e.g. --sor-chunk-worlds 32)
ROLL=(bench rollout --device cuda --steps 20 --warmup 200 --forward-backend warp ${ROLL_EXTRA:-})
for s in $STEPS; do case $s in
  warp) step warp 420 $G "${ROLL[@]}" --drones-per-plume 1 --nworld "${ROLLOUT_WORLDS:-16,128,1024}" --compare "${COMPARE:-16}" \
          --workers '' --json "$OUT/rollout_warp.json" ;;
  hotspots) step hotspots 100 $G "${ROLL[@]}" --drones-per-plume 1 --nworld "${HOTSPOT_WORLDS:-1024}" --steps 10 --compare 0 \
          --workers '' --hotspots 40 --json "$OUT/rollout_warp_hotspots.json" ;;
  shared) step shared 300 $G "${ROLL[@]}" --drones-per-plume 8 --nworld "${SHARED_WORLDS:-16,128}" --compare 0 --workers '' \
          --json "$OUT/rollout_warp_8x.json" ;;
  workers) step workers 420 $G "${ROLL[@]}" --drones-per-plume "${WORKERS_DPP:-1}" --nworld "${WORLDS:-1024}" --compare 0 \
          --workers "${WORKERS:-4,8}" --json "$OUT/rollout_workers.json" ;;
  mtests) step mtests 120 python3 -m pytest -q -p no:cacheprovider tests/test_mission_devices.py ;;
  overlap) step overlap 420 $G "${ROLL[@]}" --drones-per-plume 1 --nworld "${ROLLOUT_WORLDS:-1024}" --compare 16 \
          --overlap-compare "${OVERLAP_WORLDS:-1024}" --workers '' --json "$OUT/rollout_overlap${TAG:-}.json" ;;
esac; done
tail -c 6000 "$LOG"
