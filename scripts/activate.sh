# shellcheck shell=bash
# Source this file (after scripts/setup.sh) to get the workspace in an interactive shell:
#   source scripts/activate.sh
# It exports the same environment the demo and the tests use.
_ws_here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=scripts/env.sh
source "${_ws_here}/env.sh"
if [ ! -f "${WS_ROOT}/install/setup.bash" ]; then
  echo "[activate] run scripts/setup.sh first" >&2
else
  _export_env
  # shellcheck disable=SC1091
  source "${WS_ROOT}/install/setup.bash"
  case ":${AMENT_PREFIX_PATH}:" in *":${VENV}:"*) ;; *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH}:${VENV}" ;; esac
  echo "[activate] workspace environment ready (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0})"
fi
unset _ws_here
