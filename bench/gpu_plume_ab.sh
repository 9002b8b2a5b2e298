#!/usr/bin/env bash
# The graphed fluid step on a GPU, this tree against older ones, alternated (bench/lean_warp.sh's
# second call, after bench/gpu_estimators.sh on the same warm machine): each TREES entry is a folder
# holding an older gsl_mujoco (made with `git archive REV gsl_mujoco | tar -x -C FOLDER`, left
# untracked so that it travels with the working tree). Runs ROUNDS (default 2) rounds of
# `gsl bench plume --graph-worlds $AB_WORLDS --sor-chunks $AB_CHUNKS` in each tree and this one,
# JSON as $OUT/plume_<tree>_<round>.json, log $OUT/ab.log (AB_DEVICE=cpu AB_WORLDS=2 AB_CHUNKS=1 tries
# it on a CPU).
set -u
OUT=${OUT:-bench/results/gpu}
export OMP_NUM_THREADS=2
. "$(dirname "$0")/lean_env.sh" || exit 3
start_log ab.log
ARGS=(bench plume --device "${AB_DEVICE:-cuda}" --graph-worlds "${AB_WORLDS:-1024}" --sor-chunks "${AB_CHUNKS:-32,64}" --repeats 3)
for tree in ${TREES:-}; do       # the CLI imports gsl_mujoco.agents: link this tree's, as gpu_env.sh does here
  ln -sfn "$PWD/agents" "$tree/gsl_mujoco/agents" && ln -sfn "$PWD/models" "$tree/gsl_mujoco/models"
done
for round in $(seq "${ROUNDS:-2}"); do
  for tree in ${TREES:-} .; do
    name=$(basename "$(cd "$tree" && pwd)"); [ "$tree" = . ] && name=new
    (cd "$tree" && PYTHONPATH=/tmp/site2:$PWD step "$name$round" 150 $G "${ARGS[@]}" --json "$OUT/plume_${name}_$round.json")
  done
done
python3 - "$OUT" <<'PY' >> "$LOG"
import glob, json, sys
for path in sorted(glob.glob(f"{sys.argv[1]}/plume_*_*.json")):
    rows = json.load(open(path)).get("graph_wind", [])
    print(path.rsplit("/", 1)[-1], [(r["worlds"], r["sor_chunk_worlds"], round(r["ms_per_step"], 2),
                                     round(r.get("sor_ms_per_step", float("nan")), 2)) for r in rows])
PY
tail -c 5000 "$LOG"
