"""Adapters that training frameworks load by class or config file (BenchMARL:
:mod:`uav_fleet_env.integrations.benchmarl_task`). Each imports its framework on first use, so
the package imports without it."""
