#!/usr/bin/env bash
# Run the test suite: set up (skipped where done; Ray included, for the tests of
# `experiment --backend ray`), then every package's tests with `colcon test` (in the
# background, their output shown when they end) beside the workspace tests (tests/) with
# pytest. Exits non-zero on any failure.
#
# Usage: scripts/test.sh [--package NAME]... [PYTEST ARGUMENTS]
#   --package NAME  only the tests of NAME: rl_common, rl_env, rl_agent, rl_experiment,
#                   car_interface, or workspace (tests/); may be repeated
#   PYTEST ARGUMENTS go to every pytest run (pytest rejects what it does not know); a
#                   test's path among them runs that path alone
# With --package or pytest arguments the selected test folders run one pytest each, without
# colcon: the quick way to run some tests. Examples:
#   scripts/test.sh -k roundtrip -x
#   scripts/test.sh --package rl_agent
#   scripts/test.sh tests/test_nodes.py::test_help_of_every_executable
set -uo pipefail
WS_TAG=test
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
PACKAGES=(rl_common rl_env rl_agent rl_experiment car_interface)
selected=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage_from_header "$0"; exit 0 ;;
    --package)
      [ $# -ge 2 ] || die "--package needs a name (try --help)" 2
      case " ${PACKAGES[*]} workspace " in
        *" $2 "*) selected+=("$2") ;;
        *) die "unknown package '$2'; one of: ${PACKAGES[*]} workspace" 2 ;;
      esac
      shift 2 ;;
    *) break ;;
  esac
done
set -e
ws_setup --ray
set +e
cd "${WS_ROOT}"
status=0
start=${SECONDS}

if [ ${#selected[@]} -eq 0 ] && [ $# -eq 0 ]; then
  # The two halves run side by side: the package tests are mostly one CPU-bound pytest
  # (rl_agent's), the workspace tests mostly wait on node processes.
  packages_log="${WS_ROOT}/log/package_tests.log"
  mkdir -p "${WS_ROOT}/log"
  say "package tests (colcon test) in the background, output in ${packages_log#"${WS_ROOT}"/}, shown when they end"
  rm -rf build/*/test_results build/*/pytest.xml
  # in its own process group, so that an interrupted run stops it whole
  setsid --wait colcon test --return-code-on-test-failure --event-handlers console_direct+ status- \
    --pytest-args --durations=15 >"${packages_log}" 2>&1 &
  packages_pid=$!
  trap 'kill -- "-${packages_pid}" 2>/dev/null' EXIT
  say "workspace tests: pytest tests/"
  python -m pytest tests --durations=15 || status=1
  say "workspace tests done; waiting for the package tests"
  wait "${packages_pid}" || status=1
  trap - EXIT
  cat "${packages_log}"
  colcon test-result --all || true
else
  for arg in "$@"; do  # a path given: pytest runs just that
    if [[ "${arg}" != -* && -e "${arg%%::*}" ]]; then selected=(path); break; fi
  done
  [ ${#selected[@]} -gt 0 ] || selected=("${PACKAGES[@]}" workspace)
  ran=0
  for name in "${selected[@]}"; do
    case "${name}" in workspace) folder=(tests) ;; path) folder=() ;; *) folder=("${name}/test") ;; esac
    if [ ${#folder[@]} -gt 0 ] && [ ! -d "${folder[0]}" ]; then say "${name}: no tests"; continue; fi
    say "pytest ${folder[*]} $*"
    python -m pytest "${folder[@]}" "$@"
    rc=$?
    case "${rc}" in
      0) ran=1 ;;
      5) say "${name}: no test selected" ;;  # pytest's 'no tests collected'
      *) ran=1; status=1 ;;
    esac
  done
  if [ "${ran}" -eq 0 ]; then say "no test matched the selection"; status=1; fi
fi

if [ "${status}" -eq 0 ]; then
  say "all tests passed ($((SECONDS - start)) s after set-up)"
else
  say "FAILED (see above; $((SECONDS - start)) s after set-up)"
fi
exit "${status}"
