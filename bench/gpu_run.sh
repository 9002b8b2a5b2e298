#!/usr/bin/env bash
# The GPU measurements in one run, on a machine where `. .whl4/device-install` (see
# ../shared/hooks/device-wheels) has installed Warp, MuJoCo (Warp), dm_control and ProxSuite.
# Writes JSON and one log under $OUT (default bench/results/gpu); the card's name opens run.log.
# Knobs (environment): CONFIGS (Table I rows to evaluate, ';'-separated; default all five; empty:
# none), EPISODES (per row, default 100), PAPER_TIMEOUT [s], SKIP_TESTS, SKIP_ROLLOUT, POLICY_DIR
# (stage1.pt.. to evaluate instead of the shipped policies), ROW_WORKERS (processes per row, default 4).
set -u
OUT=${OUT:-bench/results/gpu}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/gpu_env.sh"
start_log run.log
if [ -z "${SKIP_TESTS:-}" ]; then
timeout 120 python3 -m pytest -q -p no:cacheprovider tests/test_plume_devices.py 2>&1 | tail -3 | tee -a "$LOG"
GSL_VEHICLE_TEST_DEVICE=cuda timeout 150 python3 -m pytest -q -p no:cacheprovider \
  tests/test_backend_parity.py -m "slow or not slow" 2>&1 | tail -3 | tee -a "$LOG"
timeout 120 $G bench plume --device cuda --json "$OUT/plume.json" > /dev/null 2>> "$LOG"
fi
# The rollout benchmark first, alone on the machine, so that its timings are not shared. Its short
# warm-up (40 steps) leaves only 0-15% of the drones tracking: the training state (--warmup 400,
# ~60% tracking) at 1 024 drones would not fit in one 10-minute call.
if [ -z "${SKIP_ROLLOUT:-}" ]; then
timeout 240 $G bench rollout --device cuda --nworld 1,16,128 --drones-per-plume 1,8 --steps 40 --warmup 40 \
  --compare 16 --workers '' --json "$OUT/rollout.json" > /dev/null 2>> "$LOG"
# the estimators' forward model on the GPU (ForwardConfig.backend warp), with the host's hotspots,
# and the kernels' CUDA-vs-CPU agreement and cost per pair
timeout 200 $G bench rollout --device cuda --forward-backend warp --nworld 128 --drones-per-plume 1 --steps 20 \
  --warmup 200 --compare 16 --workers '' --hotspots 25 --json "$OUT/rollout_warp.json" > /dev/null 2>> "$LOG"
timeout 60 python3 bench/gpu_kernels_check.py > "$OUT/kernels.json" 2>> "$LOG"
# the autonomy is numpy on the host: worker processes (one CUDA context each) use its cores
timeout 300 $G bench rollout --device cuda --nworld 128 --drones-per-plume 1,8 --steps 20 --warmup 20 \
  --compare 0 --workers 1,8,16 --json "$OUT/rollout_workers.json" > /dev/null 2>> "$LOG"
fi
# The Table I rows, 100 episodes each (4 batches over ROW_WORKERS processes), in parallel on the machine's CPU
# cores (the autonomy runs on the CPU, the plume on the GPU).
EPIS=${EPISODES:-100}
IFS=';' read -r -a ROWS <<< "${CONFIGS-MLE+EMGR;MLE+EMGR+PF+KL;Stage 1;Stage 2;Stage 3}"
for cfg in "${ROWS[@]}"; do
  timeout ${PAPER_TIMEOUT:-480} $G paper --only "$cfg" --episodes "$EPIS" --batch $((EPIS / 4)) \
    --workers "${ROW_WORKERS:-4}" --device cuda --out "$OUT/paper" ${POLICY_DIR:+--policy-dir "$POLICY_DIR"} \
    --no-progress >> "$LOG.paper" 2>&1 &
done
wait
tail -20 "$LOG.paper" >> "$LOG" 2>/dev/null; rm -f "$LOG.paper"
# keep only the per-configuration JSON of the paper run (tables and figures are drawn at home)
rm -f "$OUT/paper/tables.md" "$OUT/paper/results.json" "$OUT/paper/"*.png
ls -la "$OUT" "$OUT/paper" | tee -a "$LOG"
