#!/usr/bin/env bash
# Candidate policies against the shipped ones, on the same 100 episodes per row, in one GPU call
# (after `. .whl3/device-install`): Table I/II of all five rows with the candidates (CANDIDATES,
# a folder with stage1.pt..), the three SAC rows with the shipped policies, and both baselines on
# Stage 1 scenes. Everything lands in $OUT/compare.tgz (one file: at most 8 come back).
set -u
OUT=${OUT:-bench/results/gpu_compare}
CANDIDATES=${CANDIDATES:-cand}
W=${ROW_WORKERS:-2}
mkdir -p "$OUT/work"
export SKIP_TESTS=1 SKIP_ROLLOUT=1 ROW_WORKERS=$W PAPER_TIMEOUT=${PAPER_TIMEOUT:-540}
OUT="$OUT/work/new" POLICY_DIR="$CANDIDATES" bash bench/gpu_run.sh > /dev/null 2>&1 &
OUT="$OUT/work/shipped" CONFIGS="Stage 1;Stage 2;Stage 3" bash bench/gpu_run.sh > /dev/null 2>&1 &
for d in /tmp/site/cmeel.prefix/lib/python3*/site-packages; do [ -d "$d" ] && export PYTHONPATH="$PYTHONPATH:$d"; done
mkdir -p "$OUT/work/stage1_baselines"
for m in emgr emgr-pf-kl; do
  timeout "$PAPER_TIMEOUT" python3 -m gsl_mujoco.cli eval --method $m --stage 1 --episodes 100 --batch 25 \
    --workers "$W" --device cuda --no-progress --json "$OUT/work/stage1_baselines/$m.json" > /dev/null 2>&1 &
done
wait
tar czf "$OUT/compare.tgz" -C "$OUT/work" . && rm -rf "$OUT/work"
ls -la "$OUT"
