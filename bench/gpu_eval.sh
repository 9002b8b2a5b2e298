#!/usr/bin/env bash
# Evaluations on a GPU machine (after `. .whl4/device-install`, see bench/README.md), all at once:
# EVALS lists them, ';'-separated, each "method:stage[:policy_file[:overrides[:action]]]" (e.g.
# "hint:1;sac:1:cand/stage1.pt", "emgr-pf-kl:1::supervisor.d_sigma=30,pf.forgetting=1", "sac:1:::mean":
# overrides are `gsl eval --set`s, ','-separated; action is the SAC policy's, sample (default) or mean),
# EPISODES per evaluation (default 100, in 4 batches over EVAL_WORKERS processes, default 4), SEED the
# scenes' seed (default 0, the README's scenes; another seed gives held-out scenes). Writes one
# `gsl eval --json` file per evaluation (records without traces) and eval.log under $OUT.
set -u
OUT=${OUT:-bench/results/gpu_eval}
. "$(dirname "$0")/gpu_env.sh"
EPIS=${EPISODES:-100}
start_log eval.log
IFS=';' read -r -a RUNS <<< "${EVALS:?set EVALS}"
for spec in "${RUNS[@]}"; do
  IFS=':' read -r method stage policy sets action <<< "$spec"
  name="${method}_stage${stage}${policy:+_$(basename "$policy" .pt)}${sets:+_$(echo "$sets" | tr -c 'a-zA-Z0-9_.\n' '-')}"
  name="$name${action:+_$action}${SEED:+_seed$SEED}"
  SET_ARGS=()
  IFS=',' read -r -a SET_LIST <<< "${sets:-}"
  for kv in "${SET_LIST[@]}"; do SET_ARGS+=(--set "$kv"); done
  timeout "${EVAL_TIMEOUT:-540}" $G eval --method "$method" --stage "$stage" "${SET_ARGS[@]}" \
    --episodes "$EPIS" --batch $((EPIS / 4)) --workers "${EVAL_WORKERS:-4}" --device "${DEVICE:-cuda}" --no-progress \
    --action "${action:-sample}" --seed "${SEED:-0}" \
    ${policy:+--policy-file "$policy"} --json "$OUT/$name.json" > "$OUT/$name.txt" 2>&1 &
done
wait
# each job's Table I row; a job that failed leaves its last lines (its error) instead
for f in "$OUT"/*.txt; do echo "== $f"; grep "^|" "$f" | sed -n 3p | grep . || tail -3 "$f"; done | tee -a "$LOG"
rm -f "$OUT"/*.txt
# traces are drawn at home from full runs only: keep the records small
python3 - "$OUT" <<'PY'
import glob, json, sys
for p in glob.glob(sys.argv[1] + "/*.json"):
    d = json.load(open(p))
    for r in d.get("records", []):
        r.pop("trace", None)
    json.dump(d, open(p, "w"), indent=1)
PY
ls -la "$OUT"
