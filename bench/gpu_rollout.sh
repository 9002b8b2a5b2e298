#!/usr/bin/env bash
# The many-worlds measurements (issue 5) in one run on a GPU machine, after `. .whl4/device-install`
# (bench/README.md), the headline first (a call cut short keeps what ran): the closed loop with the
# warp backend (the estimators on the card) and the batched-vs-separate comparison, the CPU-vs-CUDA
# plume and estimator tests, the estimators' time per block on the card (estimation_warp.json), the
# graphed fluid step with each SOR solver (plume_sor_solvers.json), then (without QUICK) the fluid
# step as one CUDA graph per batch
# size, the host hotspots of 16 worlds and the numpy backend. JSON and run.log under $OUT (default
# bench/results/gpu).
# Knobs: GRAPH_WORLDS, ROLLOUT_WORLDS, ESTIMATION_WORLDS, SOLVER_WORLDS, SOR_SOLVERS (comma lists), QUICK (set: skip the
# graph sweep, the hotspots and the numpy backend).
set -u
OUT=${OUT:-bench/results/gpu}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/gpu_env.sh"
start_log run.log
ROLL=(bench rollout --device cuda --drones-per-plume 1 --workers '')
step warp 300 $G "${ROLL[@]}" --forward-backend warp --nworld "${ROLLOUT_WORLDS:-16,128,512}" --steps 20 --warmup 200 --compare 16 \
  --json "$OUT/rollout_warp.json"
WARP_RC=$RC
step tests 180 python3 -m pytest -q -p no:cacheprovider tests/test_plume_devices.py tests/test_estimators_devices.py
step estimation 120 $G bench estimation --device cuda --forward-backend warp --worlds "${ESTIMATION_WORLDS:-16,128,1024,4096}" \
  --repeats 5 --json "$OUT/estimation_warp.json"
step sor_solvers 180 $G bench plume --device cuda --graph-worlds "${SOLVER_WORLDS:-128,1024}" \
  --sor-solvers "${SOR_SOLVERS:-512x8,1024x4,256x8,1024x1}" --repeats 3 --json "$OUT/plume_sor_solvers.json"
if [ "$WARP_RC" != 0 ]; then      # the warp backend failed: the numpy backend's closed loop instead
step numpy_fallback 150 $G "${ROLL[@]}" --nworld "${ROLLOUT_WORLDS:-16,128,512}" --steps 20 --warmup 200 \
  --compare 0 --json "$OUT/rollout_numpy.json"
fi
if [ -z "${QUICK:-}" ]; then
step plume 180 $G bench plume --device cuda --graph-worlds "${GRAPH_WORLDS:-1,16,64,128,256,512,1024,4096,8192}" \
  --json "$OUT/plume.json"
step hotspots 90 $G "${ROLL[@]}" --forward-backend warp --nworld 16 --steps 40 --warmup 200 --compare 0 \
  --hotspots 40 --json "$OUT/rollout_warp16_hotspots.json"
step numpy 150 $G "${ROLL[@]}" --nworld 128 --steps 20 --warmup 200 --compare 16 --json "$OUT/rollout_numpy.json"
fi
ls -la "$OUT" | tee -a "$LOG"
