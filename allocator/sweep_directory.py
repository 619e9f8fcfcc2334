"""The sweep directory's version marker (``uav_sweep.json``; needs no Ray).

Every sweep directory holds a marker with its format, the package and Ray versions, the search
space and the command. :func:`prepare_directory` creates it, or checks it before a sweep
continues: another format, another Ray minor version (Tune's saved state does not carry across)
or another search space is refused with a message that says what to do.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import uav_fleet_env
from allocator.sweep_spec import SweepError, SweepSpec
from baselines.results_io import write_file

SWEEP_FORMAT = "uav-fleet-rl/sweep/2"
"""Layout of a sweep directory; a directory with another format is refused, not guessed at."""
MARKER = "uav_sweep.json"
"""The version marker (format, versions, search space, command) in every sweep directory."""


def _ray_minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def prepare_directory(
    out: Path, spec: SweepSpec | None, ray_version: str, command: str
) -> SweepSpec:
    """Create ``out`` with its marker, or check an existing one; returns the spec to run.

    An existing sweep continues only with the same format, the same Ray minor version (Tune's
    saved state does not carry across) and the same search space (``spec=None`` takes the saved
    one).
    """
    marker = out / MARKER
    if marker.is_file():
        try:
            meta = json.loads(marker.read_text())
        except json.JSONDecodeError as err:
            raise SweepError(f"{marker} is corrupt ({err}); start a new sweep elsewhere") from err
        found = meta.get("format")
        if found != SWEEP_FORMAT:
            raise SweepError(
                f"{out} is a sweep directory of format {found!r} (uav-fleet-rl "
                f"{meta.get('version', '?')}); this version reads {SWEEP_FORMAT!r}. Continue it "
                "with the version that wrote it, or start a new sweep with another --out"
            )
        saved_ray = str(meta.get("ray_version", "?"))
        if _ray_minor(saved_ray) != _ray_minor(ray_version):
            raise SweepError(
                f"{out} was written by Ray {saved_ray}, this is Ray {ray_version}: Tune's saved "
                f"state does not carry across Ray versions. Install ray=={saved_ray} to continue "
                "it, or start a new sweep with another --out"
            )
        saved = SweepSpec.from_dict(meta["spec"], source=str(marker))
        if spec is not None and spec.to_dict() != saved.to_dict():
            changed = sorted(k for k, v in spec.to_dict().items() if saved.to_dict()[k] != v)
            raise SweepError(
                f"{out} holds a sweep with a different search space ({', '.join(changed)} "
                f"differ): run `python -m allocator.sweep --out {out}` to continue it as it was, "
                "or choose another --out for the new one"
            )
        return saved
    if out.exists() and any(out.iterdir()):
        raise SweepError(
            f"{out} exists and is not a sweep directory (no {MARKER}); choose another --out"
        )
    if spec is None:
        raise SweepError(
            f"{out} holds no sweep to continue; give a search space "
            "(--spec, --seeds, --n-uavs-list, --policies, --grid)"
        )
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": SWEEP_FORMAT,
        "version": uav_fleet_env.__version__,
        "ray_version": ray_version,
        "spec": spec.to_dict(),
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    write_file(marker, json.dumps(meta, indent=2) + "\n")
    return spec
