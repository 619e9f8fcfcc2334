# uav_fleet_v0.parallel_env(**this): the paper's fleet; the episode ends at the first failure
# (or after the env's default max_cycles).
n_uavs: 4
