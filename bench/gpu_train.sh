#!/usr/bin/env bash
# The curriculum on a GPU machine (after `. .whl4/device-install`, see bench/README.md), resumable:
# run it again on the same warm machine and it continues where the last call stopped. The run folder
# stays on the machine (RUN, default runs/gpu); what comes back under $OUT is each stage's policy
# file (stageN.pt), the progress.json files (progress.tgz) and the log. Knobs (environment): STEPS
# (transitions per stage), WORKERS, PLUMES, DPP, EVAL_EPISODES, TRAIN_TIMEOUT [s]; BASELINES=1 also
# evaluates the two baselines (Table I rows, 100 episodes each) on the spare cores meanwhile.
set -u
OUT=${OUT:-bench/results/gpu_train}
RUN=${RUN:-runs/gpu}
mkdir -p "$OUT" "$RUN"
. "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee -a "$OUT/train.log"
if [ -n "${BASELINES:-}" ]; then
  for cfg in "MLE+EMGR" "MLE+EMGR+PF+KL"; do
    $G paper --only "$cfg" --episodes 100 --batch 25 --workers 2 --device cuda --out "$OUT/paper" \
      --no-progress >> "$RUN/baselines.log" 2>&1 &
  done
fi
resume=""
[ -f "$RUN/stage1/progress.json" ] && resume="--resume"
timeout "${TRAIN_TIMEOUT:-540}" $G train --curriculum $resume --out "$RUN" --device cuda --threads 4 \
  --total-steps "${STEPS:-120000}" --plumes "${PLUMES:-16}" --drones-per-plume "${DPP:-4}" \
  --workers "${WORKERS:-8}" --updates-per-step 0.25 --hidden 128 --critic-warmup 2000 \
  --learning-starts 3000 --bc-steps 3000 --eval-every "${STEPS:-120000}" \
  --eval-episodes "${EVAL_EPISODES:-32}" --eval-drones-per-plume 4 --checkpoint-every 20000 \
  --no-progress >> "$OUT/train.log" 2>&1
echo "train exit $?" >> "$OUT/train.log"
wait
[ -f "$RUN/baselines.log" ] && tail -30 "$RUN/baselines.log" >> "$OUT/train.log"
for s in 1 2 3; do [ -f "$RUN/stage$s/policy_best.pt" ] && cp "$RUN/stage$s/policy_best.pt" "$OUT/stage$s.pt"; done
tar czf "$OUT/progress.tgz" "$RUN"/stage*/progress.json 2>/dev/null   # at most 8 files come back
rm -f "$OUT/paper/tables.md" "$OUT/paper/results.json" "$OUT/paper/"*.png
tail -5 "$OUT/train.log"; ls -la "$OUT"
