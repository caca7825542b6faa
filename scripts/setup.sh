#!/usr/bin/env bash
# Set up the workspace only: check the tools, create .venv from requirements/lock.txt, build
# with colcon. Each step is skipped when already done; demo.sh and test.sh call the same steps.
#
# Usage: scripts/setup.sh [--ray]
#   --ray   also install Ray (requirements/lock-ray.txt), which only `experiment --backend
#           ray` uses; scripts/test.sh installs it to test that backend
# Then: source scripts/activate.sh
set -euo pipefail
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage_from_header "$0"; exit 0 ;;
    --ray) extra=(--ray); shift ;;
    *) die "unknown argument '$1' (try --help)" 2 ;;
  esac
done
ws_setup "${extra[@]}"
say "done; to use the workspace in a shell: source scripts/activate.sh"
