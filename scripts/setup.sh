#!/usr/bin/env bash
# Set up the workspace only: check tools, create .venv from requirements/lock.txt, build with
# colcon. Each step is skipped when already done. demo.sh and test.sh call the same steps.
set -euo pipefail
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
case "${1:-}" in
  -h|--help) sed -n '2,3s/^# //p' "$0"; exit 0 ;;
  "") ;;
  *) die "unknown argument '$1' (try --help)" ;;
esac
ws_setup
say "done; to use the workspace in a shell: source scripts/activate.sh"
