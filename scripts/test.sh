#!/usr/bin/env bash
# Run the whole test suite: set up (skipped where done), then `colcon test` over every
# package and pytest over the workspace tests in tests/. Exits non-zero on any failure.
# Extra arguments go to the workspace pytest run (for example: -k roundtrip -x).
set -uo pipefail
WS_TAG=test
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
case "${1:-}" in
  -h|--help) sed -n '2,4s/^# //p' "$0"; exit 0 ;;
esac
set -e
ws_setup
set +e
cd "${WS_ROOT}"
status=0

say "package tests: colcon test --return-code-on-test-failure"
rm -rf build/*/test_results build/*/pytest.xml
colcon test --return-code-on-test-failure --event-handlers console_direct+ status- || status=1
colcon test-result --all || true

say "workspace tests: pytest tests/"
python -m pytest tests "$@" || status=1

if [ "${status}" -eq 0 ]; then say "all tests passed"; else say "FAILED (see above)"; fi
exit "${status}"
