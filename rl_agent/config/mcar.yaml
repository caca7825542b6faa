# TEXPLORE on Mountain Car, planning on a grid (the release's --nstates option; its default
# plans on exact states). Read by the agent node and by experiment:
#   ros2 run rl_agent agent --ros-args --params-file rl_agent/config/mcar.yaml
#   experiment --config rl_agent/config/mcar.yaml --env mcar --nepisodes 20 --rollouts 500
#
# Why: with exact states every rollout step of UCT reaches a continuous state it has never
# seen, so no node gathers visits and the search cannot back up the goal's value through
# hundreds of steps: with the defaults every episode from the 10th on hit the 1000-step
# cap. nstates 10 plans on 10 bins per feature (the model is still trained on exact states
# and the rollout tracks the true state), so nodes are shared across rollouts and steps.
# The model stays the default C4.5 forest. docs/benchmarks.md has the figures.
rl_agent:
  ros__parameters:
    agent: texplore
    nstates: 10
