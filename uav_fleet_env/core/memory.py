"""What a batch of fleets may take of the machine's memory: larger ones are refused with a
``ValueError`` naming the size that does not fit, before anything of that size is allocated."""

from __future__ import annotations

MAX_FLEET_BYTES = 2 * 1024**3
"""Memory one fleet (one episode slot) may need: larger fleets are refused with a ``ValueError``
naming ``n_uavs`` instead of allocating until the process is killed (``n_uavs=10**9``)."""

MAX_BATCH_BYTES = 8 * 1024**3
"""Memory a whole batch of fleets may need (a third of these machines): ``reset`` with more
episodes than fit is refused naming the batch size, before any is drawn."""

BYTES_PER_COMPONENT = 400
"""Peak memory of a reset or a mission per component of a fleet, measured: its state and hidden
parameters (6 float64), its wear moments (2 float64), the noise buffer (16 missions of 2
float32) and one mission's temporaries (the failing mission's, which hold the most)."""


def fleet_bytes(n_uavs: int, n_components: int) -> int:
    """Estimated peak memory of one fleet's components, before what a rule set adds (exact
    Python ints)."""
    return int(n_uavs) * int(n_components) * BYTES_PER_COMPONENT


def _show(n: int, scale: int = 1) -> str:
    # The counts are Python ints of any size: beyond float64, or too long for str().
    if n.bit_length() >= 1000:
        return f"2**{n.bit_length() - 1 - (scale.bit_length() - 1)}"
    return str(n) if scale == 1 else f"{n / scale:.4g}"


def check_batch_memory(n_fleets: int, n_uavs: int, n_components: int) -> None:
    """Refuse a batch of ``n_fleets`` fleets beyond ``MAX_BATCH_BYTES`` (a ``ValueError`` saying
    how much it would need), before anything of that size is allocated."""
    need = n_fleets * fleet_bytes(n_uavs, n_components)
    if need > MAX_BATCH_BYTES:
        raise ValueError(
            f"a batch of {n_fleets} fleets of {n_uavs} UAVs needs about "
            f"{need / 1024**3:.4g} GiB, above MAX_BATCH_BYTES = "
            f"{MAX_BATCH_BYTES / 1024**3:.4g} GiB; step fewer fleets at once"
        )


def check_fleet_memory(n_uavs: int, n_components: int, extra: int = 0, why: str = "") -> None:
    """Refuse a fleet whose estimated memory (plus ``extra`` bytes) exceeds ``MAX_FLEET_BYTES``."""
    need = fleet_bytes(n_uavs, n_components) + extra
    if need > MAX_FLEET_BYTES:
        raise ValueError(
            f"n_uavs={_show(n_uavs)} with {_show(n_components)} components per UAV "
            f"(2 n_hover_motors + 2) needs about {_show(need, 2**30)} GiB per fleet{why}, above "
            f"the limit MAX_FLEET_BYTES = {MAX_FLEET_BYTES / 2**30:.4g} GiB"
        )
