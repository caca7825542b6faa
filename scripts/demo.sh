#!/usr/bin/env bash
# The default demo: set up (skipped where done), then start an env node and an agent node
# that learn over ROS 2 topics, print what they do, and stop after a few episodes.
#
# Usage: scripts/demo.sh [--env NAME] [--agent NAME] [--episodes N] [--seed N]
#   --env       domain served by the env node (default: taxi)
#   --agent     agent run by the agent node (default: random)
#   --episodes  episodes before the agent stops (default: 3)
#   --seed      seed of the env and the agent (default: 1)
# ROS_DOMAIN_ID is taken from the environment, else chosen at random in 1-100; discovery
# stays on localhost.
set -euo pipefail
WS_TAG=demo
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
env_name=taxi agent=random episodes=3 seed=1
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) sed -n '2,12s/^# \{0,1\}//p' "$0"; exit 0 ;;
    --env|--agent|--episodes|--seed)
      [ $# -ge 2 ] || die "$1 needs a value (try --help)"
      case "$1" in
        --env) env_name=$2 ;; --agent) agent=$2 ;; --episodes) episodes=$2 ;; --seed) seed=$2 ;;
      esac
      shift 2 ;;
    *) die "unknown argument '$1' (try --help)" ;;
  esac
done
[[ "${episodes}" =~ ^[1-9][0-9]*$ ]] || die "--episodes must be a positive integer, got '${episodes}'"
[[ "${seed}" =~ ^[0-9]+$ ]] || die "--seed must be a non-negative integer, got '${seed}'"

ws_setup
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"
say "ROS_DOMAIN_ID=${ROS_DOMAIN_ID}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE}"

env_pid=""
cleanup() {
  if [ -n "${env_pid}" ] && kill -0 "${env_pid}" 2>/dev/null; then
    kill -INT "${env_pid}" 2>/dev/null || true
    for _ in 1 2 3 4 5 6 7 8 9 10; do kill -0 "${env_pid}" 2>/dev/null || break; sleep 0.2; done
    kill -KILL "${env_pid}" 2>/dev/null || true
  fi
}
trap cleanup EXIT INT TERM

say "starting env node: env=${env_name} seed=${seed}"
"${WS_ROOT}/install/rl_env/lib/rl_env/env" --ros-args -p "env:=${env_name}" -p "seed:=${seed}" &
env_pid=$!
say "starting agent node: agent=${agent} seed=${seed} episodes=${episodes}"
"${WS_ROOT}/install/rl_agent/lib/rl_agent/agent" --ros-args \
  -p "agent:=${agent}" -p "seed:=${seed}" -p "episodes:=${episodes}"
say "agent finished; stopping the env node"
