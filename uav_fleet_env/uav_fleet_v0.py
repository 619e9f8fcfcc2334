from pettingzoo.utils.conversions import parallel_to_aec

from . import uav_fleet
from .checks import check_kwargs
from .uav_fleet import UAVFleetParallelEnv

__doc__ = uav_fleet.__doc__
__all__ = ["UAVFleetParallelEnv", "env", "parallel_env", "raw_env"]


def parallel_env(**kwargs) -> UAVFleetParallelEnv:
    """The native ParallelEnv (see the module docstring for every argument)."""
    check_kwargs(UAVFleetParallelEnv.__init__, kwargs)
    return UAVFleetParallelEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC view of :func:`parallel_env` (``parallel_to_aec``, order enforced)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC env with the usual wrappers (``parallel_to_aec`` already enforces call order)."""
    return raw_env(**kwargs)
