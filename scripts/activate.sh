# shellcheck shell=bash
# Source this file (after scripts/setup.sh) to get the workspace in an interactive shell:
#   source scripts/activate.sh
# It exports the same environment the demo and the tests use, and puts the workspace's
# commands on PATH: rl-env (the env node), rl-agent (the agent node) and experiment.
# (`ros2 run rl_env env` / `ros2 run rl_agent agent` on a full ROS 2 install; a bare `env`
# would shadow coreutils' env.)
_ws_here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=scripts/env.sh
source "${_ws_here}/env.sh"
if [ ! -f "${WS_ROOT}/install/setup.bash" ] || [ ! -x "${VENV}/bin/python" ]; then
  echo "[activate] run scripts/setup.sh first" >&2
else
  _export_env
  _link_commands
  _source_install
  echo "[activate] workspace environment ready (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}); commands: rl-env, rl-agent, experiment (each with --help)"
fi
unset _ws_here
