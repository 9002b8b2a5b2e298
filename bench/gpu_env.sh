# Sourced by the bench/gpu_*.sh scripts on the GPU machine, after `. .whl4/device-install`.
# The repo is used in place: agents/ and models/ are installed inside gsl_mujoco by pyproject;
# without an install, links give the same import names.
ln -sfn ../agents gsl_mujoco/agents
ln -sfn ../models gsl_mujoco/models
export PYTHONUNBUFFERED=1 MUJOCO_GL=egl OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# proxsuite installs under cmeel.prefix, found through a .pth file that PYTHONPATH entries do not run
for d in "${SITE:-/tmp/site}"/cmeel.prefix/lib/python3*/site-packages; do [ -d "$d" ] && export PYTHONPATH="${PYTHONPATH:-}:$d"; done
G="python3 -m gsl_mujoco.cli"
# start_log NAME: mkdir $OUT and open its log $OUT/NAME (as $LOG) with the card's name and memory
start_log() {
  mkdir -p "$OUT"
  LOG="$OUT/$1"
  { nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || echo "no GPU"; } | tee "$LOG"
}
# step NAME SECONDS CMD...: run CMD under a time limit into $LOG, its exit status in $RC and the log
step() { local name=$1; shift; date +%T >> "$LOG"; timeout "$@" >> "$LOG" 2>&1; RC=$?; echo "$name rc $RC" >> "$LOG"; }
