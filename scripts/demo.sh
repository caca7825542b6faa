#!/usr/bin/env bash
# The demo: set up (skipped where done), then start an env node and an agent node that
# learn over ROS 2 topics, print what they do, and stop after a few episodes or steps.
#
# Usage: scripts/demo.sh [--env NAME] [--agent NAME] [--episodes N] [--steps N] [--seed N]
#   --env       domain served by the env node (default: taxi), one of:
#               taxi fuelworld mcar cartpole lightworld car2to7 car7to2 carrandom car2to5
#               fourrooms tworooms energy stocks
#   --agent     agent run by the agent node (default: random), one of:
#               random qlearner sarsa dyna savedpolicy modelbased texplore rmax
#   --episodes  episodes before the agent stops (default: 3)
#   --steps     actions before the agent stops, if that comes first (default: 10000);
#               domains that never end (lightworld, stocks, the car tasks) stop here
#   --seed      seed of the env and the agent (default: 1)
# The agent prints each episode's reward, and a line every few seconds within a long one.
# Exit codes: 0 done, 1 set-up failed, 2 a bad argument (or a node rejected its
# parameters: the node's exit code), 130 Ctrl-C. ROS_DOMAIN_ID is taken from the
# environment, else chosen at random in 1-100; discovery stays on localhost.
set -euo pipefail
WS_TAG=demo
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
env_name=taxi agent=random episodes=3 steps=10000 seed=1
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage_from_header "$0"; exit 0 ;;
    --env|--agent|--episodes|--steps|--seed)
      [ $# -ge 2 ] || die "$1 needs a value (try --help)" 2
      case "$1" in
        --env) env_name=$2 ;; --agent) agent=$2 ;; --episodes) episodes=$2 ;;
        --steps) steps=$2 ;; --seed) seed=$2 ;;
      esac
      shift 2 ;;
    *) die "unknown argument '$1' (try --help)" 2 ;;
  esac
done
[[ "${episodes}" =~ ^[1-9][0-9]*$ ]] || die "--episodes must be a positive integer, got '${episodes}'" 2
[[ "${steps}" =~ ^[1-9][0-9]*$ ]] || die "--steps must be a positive integer, got '${steps}'" 2
[[ "${seed}" =~ ^[0-9]+$ ]] || die "--seed must be a non-negative integer, got '${seed}'" 2

ws_setup
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"
export PYTHONUNBUFFERED=1 RCUTILS_LOGGING_BUFFERED_STREAM=0
say "ROS_DOMAIN_ID=${ROS_DOMAIN_ID}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE}"

env_pid="" agent_pid=""
running() {  # true while any of the given processes runs
  local pid
  for pid in "$@"; do kill -0 "${pid}" 2>/dev/null && return 0; done
  return 1
}
stop_nodes() {  # SIGINT to the nodes still running, SIGKILL to any left after 5 s
  local pid
  for pid in ${agent_pid} ${env_pid}; do kill -INT "${pid}" 2>/dev/null || true; done
  for _ in $(seq 50); do
    running ${agent_pid} ${env_pid} || break
    sleep 0.1
  done
  for pid in ${agent_pid} ${env_pid}; do kill -KILL "${pid}" 2>/dev/null || true; done
}
interrupted() {
  trap '' INT TERM
  stop_nodes
  say "interrupted; both nodes stopped"
  exit 130
}
trap stop_nodes EXIT
trap interrupted INT TERM

say "starting env node: env=${env_name} seed=${seed}"
"${WS_ROOT}/install/rl_env/lib/rl_env/env" --ros-args -p "env:=${env_name}" -p "seed:=${seed}" &
env_pid=$!
say "starting agent node: agent=${agent} seed=${seed} episodes=${episodes} steps=${steps}"
"${WS_ROOT}/install/rl_agent/lib/rl_agent/agent" --ros-args \
  -p "agent:=${agent}" -p "seed:=${seed}" -p "episodes:=${episodes}" -p "steps:=${steps}" &
agent_pid=$!

# The first node to end decides: the agent when it is done, or a node that failed.
ended="" rc=0
wait -n -p ended "${env_pid}" "${agent_pid}" || rc=$?
if [ "${ended}" = "${agent_pid}" ] && [ "${rc}" -eq 0 ]; then
  agent_pid=""
  say "agent finished; stopping the env node"
  exit 0
fi
if [ "${ended}" = "${env_pid}" ]; then
  env_pid=""
  say "error: the env node stopped (exit code ${rc}); stopping the agent node" >&2
else
  agent_pid=""
  say "error: the agent node stopped (exit code ${rc}); stopping the env node" >&2
fi
[ "${rc}" -ne 0 ] || rc=1
exit "${rc}"
