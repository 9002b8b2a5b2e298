#!/usr/bin/env bash
# The device estimators and the plume on a GPU with Warp alone (bench/lean_warp.sh): call 1 carries
# .whl5 and runs `mkdir -p /tmp/stage && cp .whl5/* /tmp/stage/`; call 2 carries .whl-all and runs
# `OUT=$OUT bash bench/gpu_estimators.sh` (then bench/gpu_lean_rollout.sh, the closed loop). The
# machine's own torch, numpy and pytest are used. Steps (STEPS, a space list, default all):
#   tests       the CPU-vs-CUDA tests of the estimators and the plume, and the kernels' lanes on the card
#   estimation  ms per block at 16-4 096 worlds (estimation_warp.json)
#   sor_solvers the graphed fluid step with each SOR solver, BLOCKxCLUSTER (plume_sor_solvers.json)
# JSON and run.log under $OUT (default bench/results/gpu).
set -u
OUT=${OUT:-bench/results/gpu}
STEPS=${STEPS:-tests estimation sor_solvers}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/lean_env.sh" || exit 3
start_log run.log
python3 -c "import torch, numpy, warp; print('torch', torch.__version__, 'numpy', numpy.__version__, 'warp', warp.__version__)" >> "$LOG" 2>&1
for s in $STEPS; do case $s in
  tests) step tests 240 python3 -m pytest -q -p no:cacheprovider tests/test_estimators_devices.py tests/test_plume_devices.py \
          tests/test_sym3.py tests/test_score_lanes.py tests/test_mle.py tests/test_particle_filter_device.py \
          tests/test_warp_util.py tests/test_warp_launch.py tests/test_forward.py ;;
  estimation) step estimation 170 $G bench estimation --device cuda --forward-backend warp \
          --worlds "${ESTIMATION_WORLDS:-16,128,1024,4096}" --repeats 5 --json "$OUT/estimation_warp.json" ;;
  sor_solvers) step sor_solvers 150 $G bench plume --device cuda --graph-worlds "${SOLVER_WORLDS:-128,1024}" \
          --sor-solvers "${SOR_SOLVERS:-512x8,1024x4,1024x1}" --repeats 3 --json "$OUT/plume_sor_solvers.json" ;;
esac; done
tail -c 6000 "$LOG"
