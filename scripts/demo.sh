#!/usr/bin/env bash
# The demo: set up (skipped where done), then TEXPLORE learns to drive a simulated car from
# 2 to 5 m/s over ROS 2: a simulated car node, the car interface node and an agent node, as
# three processes. It runs 20 episodes of 10 s, prints each episode's reward as it happens,
# and writes a CSV file and a learning-curve PNG (docs/car_interface.md). With --env, the
# other demo instead: an env node serving a domain and an agent node.
#
# Usage: scripts/demo.sh [--env NAME] [--agent NAME] [--episodes N] [--steps N] [--seed N] [--out DIR]
#   --env       run the env-node demo with this domain instead of the car, one of:
#               taxi fuelworld mcar cartpole lightworld car2to7 car7to2 carrandom car2to5
#               fourrooms tworooms energy stocks
#   --agent     agent run by the agent node (default: texplore for the car, with M5 trees,
#               2 past actions and real-time parallel UCT; random with --env), one of:
#               random qlearner sarsa dyna savedpolicy modelbased texplore rmax
#   --episodes  episodes before the agent stops (default: 20 for the car, 3 with --env)
#   --steps     with --env: actions before the agent stops, if that comes first (default:
#               10000); domains that never end (lightworld, stocks, the car tasks) stop here
#   --seed      seed of the env (or car interface) and the agent (default: 1)
#   --out       the car demo's output folder (default: log/car_demo): car_demo.csv (one row
#               per episode) and car_demo.png (the learning curve)
# The agent prints each episode's reward, and a line every few seconds within a long one;
# the car interface prints each episode's reward, control-period jitter and pedal range.
# Exit codes: 0 done, 1 set-up failed, 2 a bad argument (or a node rejected its
# parameters: the node's exit code), 130 Ctrl-C. ROS_DOMAIN_ID is taken from the
# environment, else one in 1-101 that no other demo or test on this machine holds (held
# until the demo ends: rl_common.testing's allocator); discovery stays on localhost.
set -euo pipefail
WS_TAG=demo
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
env_name="" agent="" episodes="" steps=10000 seed=1 out=""
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage_from_header "$0"; exit 0 ;;
    --env|--agent|--episodes|--steps|--seed|--out)
      [ $# -ge 2 ] || die "$1 needs a value (try --help)" 2
      case "$1" in
        --env) env_name=$2 ;; --agent) agent=$2 ;; --episodes) episodes=$2 ;;
        --steps) steps=$2 ;; --seed) seed=$2 ;; --out) out=$2 ;;
      esac
      shift 2 ;;
    *) die "unknown argument '$1' (try --help)" 2 ;;
  esac
done
if [ -n "${env_name}" ]; then
  agent=${agent:-random} episodes=${episodes:-3}
else
  agent=${agent:-texplore} episodes=${episodes:-20}
fi
[[ "${episodes}" =~ ^[1-9][0-9]*$ ]] || die "--episodes must be a positive integer, got '${episodes}'" 2
[[ "${steps}" =~ ^[1-9][0-9]*$ ]] || die "--steps must be a positive integer, got '${steps}'" 2
[[ "${seed}" =~ ^[0-9]+$ ]] || die "--seed must be a non-negative integer, got '${seed}'" 2

ws_setup
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  ROS_DOMAIN_ID="$("${VENV}/bin/python" -m rl_common.testing --hold-domain-id $$)" \
    || die "cannot choose a ROS_DOMAIN_ID (set one: ROS_DOMAIN_ID=N scripts/demo.sh)" 1
fi
export ROS_DOMAIN_ID
export PYTHONUNBUFFERED=1 RCUTILS_LOGGING_BUFFERED_STREAM=0
say "ROS_DOMAIN_ID=${ROS_DOMAIN_ID}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE}"

# The nodes, as "pid:name" words; the agent comes first: it is stopped first.
nodes=()
running() {  # true while any node runs
  local entry
  for entry in "${nodes[@]}"; do kill -0 "${entry%%:*}" 2>/dev/null && return 0; done
  return 1
}
stop_nodes() {  # SIGINT to the nodes still running, SIGKILL to any left after 5 s
  local entry
  for entry in "${nodes[@]}"; do kill -INT "${entry%%:*}" 2>/dev/null || true; done
  for _ in $(seq 50); do
    running || break
    sleep 0.1
  done
  for entry in "${nodes[@]}"; do kill -KILL "${entry%%:*}" 2>/dev/null || true; done
}
forget() {  # forget the node with pid $1 (it has ended)
  local entry kept=()
  for entry in "${nodes[@]}"; do [ "${entry%%:*}" = "$1" ] || kept+=("${entry}"); done
  nodes=("${kept[@]}")
}
name_of() {  # the name of the node with pid $1
  local entry
  for entry in "${nodes[@]}"; do [ "${entry%%:*}" != "$1" ] || echo "${entry#*:}"; done
}
interrupted() {
  trap '' INT TERM
  stop_nodes
  if [ -n "${env_name}" ]; then
    say "interrupted; both nodes stopped"
  else
    say "interrupted; both nodes stopped (agent, car interface), and the simulated car"
  fi
  exit 130
}
trap stop_nodes EXIT
trap interrupted INT TERM

agent_args=(-p "agent:=${agent}" -p "seed:=${seed}" -p "episodes:=${episodes}")
if [ -n "${env_name}" ]; then
  say "starting env node: env=${env_name} seed=${seed}"
  "${WS_ROOT}/install/rl_env/lib/rl_env/env" --ros-args -p "env:=${env_name}" -p "seed:=${seed}" &
  nodes+=("$!:env")
  agent_args+=(-p "steps:=${steps}")
else
  out="${out:-${WS_ROOT}/log/car_demo}"
  mkdir -p "${out}" || die "cannot create the output folder ${out}" 2
  csv="${out}/car_demo.csv" png="${out}/car_demo.png"
  rm -f "${csv}"
  say "starting the simulated car and the car interface: ${episodes} episodes of 10 s, 2 -> 5 m/s, seed=${seed}"
  "${WS_ROOT}/install/car_interface/lib/car_interface/sim_car" --ros-args &
  nodes+=("$!:simulated car")
  "${WS_ROOT}/install/car_interface/lib/car_interface/car_interface" --ros-args \
    -p "episodes:=${episodes}" -p "seed:=${seed}" -p "csv:=${csv}" &
  nodes=("$!:car interface" "${nodes[@]}")
  if [ "${agent}" = texplore ]; then
    # the paper's car agent: M5 trees, k = 2, real-time UCT on the release's planning grid;
    # each state is answered at once (the car interface keeps the 10 Hz clock)
    agent_args+=(-p model:=m5tree -p history:=2 -p planner:=paralleluct -p actrate:=10.0
                 -p immediate:=true -p bins:=12,120,4,10)
  fi
fi
say "starting agent node: agent=${agent} seed=${seed} episodes=${episodes}"
"${WS_ROOT}/install/rl_agent/lib/rl_agent/agent" --ros-args "${agent_args[@]}" &
agent_pid=$!
nodes=("${agent_pid}:agent" "${nodes[@]}")

# The first node to end decides: the agent (or, for the car, the interface) when it is
# done, or a node that failed.
ended="" rc=0
wait -n -p ended "${nodes[@]%%:*}" || rc=$?
name="$(name_of "${ended}")"
forget "${ended}"
if [ "${rc}" -ne 0 ] || { [ "${name}" != agent ] && [ "${name}" != "car interface" ]; }; then
  say "error: the ${name} node stopped (exit code ${rc}); stopping the others" >&2
  [ "${rc}" -ne 0 ] || rc=1
  exit "${rc}"
fi
if [ -n "${env_name}" ]; then
  say "agent finished; stopping the env node"
  exit 0
fi
# the agent and the car interface both end after the last episode: wait up to 10 s for both
for _ in $(seq 100); do
  alive=0
  for entry in "${nodes[@]}"; do
    case "${entry#*:}" in
      agent|"car interface") kill -0 "${entry%%:*}" 2>/dev/null && alive=1 ;;
    esac
  done
  [ "${alive}" -eq 1 ] || break
  sleep 0.1
done
say "agent and car interface finished; stopping the simulated car"
stop_nodes
nodes=()
"${VENV}/bin/python" -m car_interface.report "${csv}" --png "${png}"
say "per-episode CSV: ${csv}"
exit 0
