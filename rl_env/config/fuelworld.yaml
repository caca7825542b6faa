# Parameters of the env node for the high-variance Fuel World:
#   ros2 run rl_env env --ros-args --params-file rl_env/config/fuelworld.yaml
rl_env:
  ros__parameters:
    env: fuelworld
    highvar: true
    stochastic: true
    seed: 7
