#!/usr/bin/env bash
# The paper's setting (one drone per plume world) at scale on a GPU machine, after `. .whl4/device-install`
# (bench/README.md): the closed loop over worker processes, each driving the card with its own plume
# worlds and running the autonomy of its drones on its own host core. JSON and run.log under $OUT.
# Knobs: WORLDS (plume worlds, default 1024), WORKERS (comma list, default 8,16), BACKEND (numpy|warp).
set -u
OUT=${OUT:-bench/results/gpu}
. "$(dirname "$0")/gpu_env.sh"
start_log workers.log
nproc | sed 's/^/host cores: /' >> "$LOG"
date +%T >> "$LOG"
timeout 560 $G bench rollout --device cuda --nworld "${WORLDS:-1024}" --drones-per-plume 1 --steps 20 --warmup 200 \
  --compare 0 --forward-backend "${BACKEND:-numpy}" --workers "${WORKERS:-8,16}" \
  --json "$OUT/rollout_workers_${WORLDS:-1024}.json" >> "$LOG" 2>&1
echo "workers rc $?" >> "$LOG"
date +%T >> "$LOG"
