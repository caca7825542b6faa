# shellcheck shell=bash
# Shared set-up, sourced by scripts/demo.sh and scripts/test.sh (not run on its own).
#
# ws_setup: makes sure that
#   1. Python 3.11, cmake and a C++ compiler exist (clear message if not);
#   2. .venv exists and holds exactly requirements/lock.txt (skipped when the lock is unchanged);
#   3. the colcon workspace is built into install/ (skipped when no package source changed);
# and exports the environment the ROS 2 wheels, colcon and the installed packages need.

WS_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${WS_ROOT}/.venv"
STAMPS="${VENV}/.texplore-stamps"

say() { printf '[%s] %s\n' "${WS_TAG:-setup}" "$*"; }
die() { printf '[%s] error: %s\n' "${WS_TAG:-setup}" "$*" >&2; exit 1; }

_find_python() {
  local cand
  for cand in "${PYTHON:-}" python3.11 python3; do
    [ -n "${cand}" ] || continue
    command -v "${cand}" >/dev/null 2>&1 || continue
    if "${cand}" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "${cand}"
      return 0
    fi
  done
  return 1
}

_check_tools() {
  local py
  py="$(_find_python)" || die "Python 3.11 is required (the ROS 2 Jazzy wheels are built for CPython 3.11); found: $(python3 --version 2>&1 || echo 'no python3'). Install Python 3.11 or point PYTHON=/path/to/python3.11."
  command -v cmake >/dev/null 2>&1 || die "cmake is required to build rl_msgs (apt-get install cmake)."
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 \
    || die "a C++ compiler is required to build rl_msgs (apt-get install g++)."
  PYTHON_BIN="${py}"
}

_hash_files() {  # prints one hash over the contents and names of the given files
  sha256sum "$@" 2>/dev/null | sha256sum | cut -d' ' -f1
}

_setup_venv() {
  local want have log
  mkdir -p "${STAMPS}" 2>/dev/null || true
  if [ ! -x "${VENV}/bin/python" ]; then
    say "creating virtual environment .venv with ${PYTHON_BIN} ($("${PYTHON_BIN}" --version 2>&1))"
    "${PYTHON_BIN}" -m venv "${VENV}" || die "could not create .venv (is the venv module installed? apt-get install python3-venv)"
    mkdir -p "${STAMPS}"
  fi
  want="$(_hash_files "${WS_ROOT}/requirements/lock.txt")"
  have="$(cat "${STAMPS}/lock" 2>/dev/null || true)"
  if [ "${want}" = "${have}" ]; then
    say "virtual environment up to date (requirements/lock.txt unchanged)"
    return 0
  fi
  log="${STAMPS}/pip.log"
  say "installing pinned packages from requirements/lock.txt into .venv (log: ${log#"${WS_ROOT}"/})"
  if ! "${VENV}/bin/python" -m pip install --disable-pip-version-check --retries 2 --timeout 60 \
      -r "${WS_ROOT}/requirements/lock.txt" >"${log}" 2>&1; then
    tail -n 15 "${log}" >&2
    if grep -qiE 'connection|network|resolve|timed out|unreachable' "${log}"; then
      die "pip could not reach the package index; check the network or proxy and run again."
    fi
    die "pip could not install requirements/lock.txt (see ${log})."
  fi
  echo "${want}" >"${STAMPS}/lock"
}

_export_env() {
  local libs site
  site="$("${VENV}/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  # The ROS wheels install a ROS prefix into the venv root; colcon and CMake look there.
  export VIRTUAL_ENV="${VENV}"
  export PATH="${VENV}/bin:${PATH}"
  export AMENT_PREFIX_PATH="${VENV}${AMENT_PREFIX_PATH:+:${AMENT_PREFIX_PATH}}"
  export CMAKE_PREFIX_PATH="${VENV}${CMAKE_PREFIX_PATH:+:${CMAKE_PREFIX_PATH}}"
  # What ros_wheels_bootstrapper would otherwise do by re-executing every Python process.
  libs="${VENV}/lib"
  for d in "${site}"/ros_*.libs; do [ -d "${d}" ] && libs="${libs}:${d}"; done
  export LD_LIBRARY_PATH="${libs}${LD_LIBRARY_PATH:+:${LD_LIBRARY_PATH}}"
  export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
  # Discovery stays on this machine; logs stay in the workspace.
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  export ROS_LOG_DIR="${ROS_LOG_DIR:-${WS_ROOT}/log/ros}"
  export HOME="${HOME:-${WS_ROOT}}"
}

_package_sources() {  # every file colcon builds from, tracked or not (git ignores build output)
  if git -C "${WS_ROOT}" rev-parse --git-dir >/dev/null 2>&1; then
    git -C "${WS_ROOT}" ls-files -co --exclude-standard -- \
      rl_msgs rl_common rl_agent rl_env rl_experiment car_interface colcon.meta \
      | sed "s|^|${WS_ROOT}/|" | while read -r f; do [ -f "$f" ] && echo "$f"; done | sort
  else
    find "${WS_ROOT}"/{rl_msgs,rl_common,rl_agent,rl_env,rl_experiment,car_interface} \
      "${WS_ROOT}/colcon.meta" -type f -not -path '*/__pycache__/*' | sort
  fi
}

_build() {
  local want have log files
  mapfile -t files < <(_package_sources)
  want="$(_hash_files "${files[@]}")"
  have="$(cat "${STAMPS}/build" 2>/dev/null || true)"
  if [ "${want}" = "${have}" ] && [ -f "${WS_ROOT}/install/setup.bash" ]; then
    say "workspace build up to date (no package source changed)"
    return 0
  fi
  log="${WS_ROOT}/log/build.log"
  mkdir -p "${WS_ROOT}/log"
  say "building the workspace with colcon (log: log/build.log)"
  if ! (cd "${WS_ROOT}" && colcon build --event-handlers console_cohesion- status- \
        --cmake-args -DPython3_EXECUTABLE="${VENV}/bin/python" >"${log}" 2>&1); then
    tail -n 40 "${log}" >&2
    die "colcon build failed (see log/build.log)."
  fi
  # numba's cache checks only a function's own file: a compiled function that calls one in
  # another changed module would keep the old code. Sources changed, so drop every cache.
  find "${WS_ROOT}/install" "${WS_ROOT}"/rl_* -path '*/__pycache__/*' \
    \( -name '*.nbi' -o -name '*.nbc' \) -delete 2>/dev/null || true
  echo "${want}" >"${STAMPS}/build"
}

ws_setup() {
  _check_tools
  _setup_venv
  _export_env
  _build
  # shellcheck disable=SC1091
  set +u; source "${WS_ROOT}/install/setup.bash"; set -u
  # Sourcing the install tree puts the workspace first; the venv prefix must stay on the path.
  case ":${AMENT_PREFIX_PATH}:" in *":${VENV}:"*) ;; *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH}:${VENV}" ;; esac
}
