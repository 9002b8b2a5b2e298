#!/usr/bin/env bash
# This tree against older ones on a GPU, alternated on one warm machine (bench/lean_warp.sh's second
# call after bench/gpu_estimators.sh, or its third with AB_BENCH=rollout, which needs .whl-mj): each
# TREES entry is a folder holding an older gsl_mujoco (made with `git archive REV gsl_mujoco | tar -x
# -C FOLDER`, left untracked so that it travels with the working tree). Runs ROUNDS (default 2)
# rounds in each tree and this one, JSON as $OUT/<bench>_<tree>_<round>.json, log $OUT/ab.log:
#   AB_BENCH=plume (default)  the graphed fluid step, `gsl bench plume --graph-worlds $AB_WORLDS`, each
#                             tree with its defaults (AB_DEVICE=cpu AB_WORLDS=2 tries it on a CPU)
#   AB_EXTRA                  more options for every tree (e.g. --sor-chunks 16 for trees before
#                             session 23, which had them), AB_NEW_EXTRA for this tree only (e.g.
#                             --sor-solvers 512x8,1024x4)
#   AB_BENCH=rollout          the closed loop of the paper's setting, estimators on the card, `gsl
#                             bench rollout --nworld $AB_WORLDS --drones-per-plume $AB_DPP`, with
#                             AB_COMPARE=16 also batched vs separate stepping of 16 worlds (e.g.
#                             AB_WORLDS=16 AB_COMPARE=16: the small-batch figures, ~45 s a tree)
set -u
OUT=${OUT:-bench/results/gpu}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/lean_env.sh" || exit 3
start_log ab.log
BENCH=${AB_BENCH:-plume}
if [ "$BENCH" = rollout ]; then
  ARGS=(bench rollout --device "${AB_DEVICE:-cuda}" --forward-backend warp --steps 20 --warmup 200 --compare "${AB_COMPARE:-0}"
        --workers '' --nworld "${AB_WORLDS:-4096}" --drones-per-plume "${AB_DPP:-1}")
else
  ARGS=(bench plume --device "${AB_DEVICE:-cuda}" --graph-worlds "${AB_WORLDS:-1024}" --repeats 3 ${AB_EXTRA:-})
fi
for tree in ${TREES:-}; do       # the CLI imports gsl_mujoco.agents: link this tree's, as gpu_env.sh does here
  ln -sfn "$PWD/agents" "$tree/gsl_mujoco/agents" && ln -sfn "$PWD/models" "$tree/gsl_mujoco/models"
done
for round in $(seq "${ROUNDS:-2}"); do
  for tree in ${TREES:-} .; do
    name=$(basename "$(cd "$tree" && pwd)"); [ "$tree" = . ] && name=new
    extra=(); [ "$tree" = . ] && extra=(${AB_NEW_EXTRA:-})
    (cd "$tree" && PYTHONPATH=$PWD:$PYTHONPATH step "$name$round" 240 $G "${ARGS[@]}" "${extra[@]}" --json "$OUT/${BENCH}_${name}_$round.json")
  done
done
python3 - "$OUT" "$BENCH" <<'PY' >> "$LOG"
import glob, json, sys
for path in sorted(glob.glob(f"{sys.argv[1]}/{sys.argv[2]}_*_*.json")):
    result = json.load(open(path))
    if sys.argv[2] == "rollout":
        rows = [(r["worlds"], round(r["agent_steps_per_s"]), {k: round(v, 2) for k, v in r["ms_per_step"].items()})
                for r in result["runs"]]
        compare = result.get("batched_vs_separate")
        if compare:
            rows.append(("batched vs separate", round(compare["batched_agent_steps_per_s"]),
                         round(compare["separate_agent_steps_per_s"]), round(compare["speedup"], 2)))
    else:
        rows = [(r["worlds"], r.get("sor_chunk_worlds"), r.get("sor_streams"), r.get("sor_block_threads"),
                 r.get("sor_cluster_blocks"), round(r["ms_per_step"], 2),
                 round(r.get("sor_ms_per_step", float("nan")), 2)) for r in result.get("graph_wind", [])]
    print(path.rsplit("/", 1)[-1], rows)
PY
tail -c 5000 "$LOG"
