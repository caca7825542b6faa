#!/usr/bin/env bash
# Run the test suite: set up (skipped where done; Ray included, for the tests of
# `experiment --backend ray`), then every package's tests with `colcon test` and the
# workspace tests (tests/) with pytest. Exits non-zero on any failure.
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
  say "package tests: colcon test --return-code-on-test-failure"
  rm -rf build/*/test_results build/*/pytest.xml
  colcon test --return-code-on-test-failure --event-handlers console_direct+ status- || status=1
  colcon test-result --all || true
  say "workspace tests: pytest tests/"
  python -m pytest tests || status=1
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
