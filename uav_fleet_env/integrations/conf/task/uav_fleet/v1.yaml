# uav_fleet_v1.parallel_env(**this): UAVs fail, are repaired and maintained; the episode length
# is the scenario's (any other keyword of parallel_env can be added here and is passed on).
scenario: maintenance
n_uavs: 8
# Every UAV stays in env.agents (a down one observes it is down, its action is ignored), so the
# group keeps its size and TorchRL's PettingZooWrapper defaults fit.
agent_death: mask
