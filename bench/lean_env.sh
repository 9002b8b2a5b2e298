# Sourced by bench/gpu_estimators.sh and bench/gpu_lean_rollout.sh on the GPU machine (the lean path
# of bench/lean_warp.sh): unpacks warp from /tmp/stage (call 1) and .whl-all (call 2) into
# /tmp/site2 once, installs the mujoco and proxsuite wheels of .whl-mj there when a call carries it,
# then sets up the environment as bench/gpu_env.sh does. The machine's own torch, numpy and pytest.
mkdir -p /tmp/site2
if [ ! -d /tmp/site2/warp ]; then
  cat /tmp/stage/warp.xz.00 .whl-all/warp.xz.01 > /tmp/w.tar.xz || return 3
  python3 -c "import tarfile; tarfile.open('/tmp/w.tar.xz', 'r:xz').extractall('/tmp/site2')" || return 3
fi
if [ -d .whl-mj ] && [ ! -d /tmp/site2/mujoco ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site2 .whl-mj/*.whl || return 3
fi
export PYTHONPATH=/tmp/site2:$PWD
SITE=/tmp/site2 . "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"
