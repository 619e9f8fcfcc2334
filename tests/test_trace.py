"""Every public API replays the trace recorded in ``tests/data/trace.npz`` (made by
``python tests/trace_record.py --out tests/data/trace.npz``): a refactor changes no result.
The trace was checked bit for bit against the main before issue 26's refactors began."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from trace_record import record

TRACE = Path(__file__).parent / "data" / "trace.npz"


@pytest.fixture(scope="module")
def replay() -> dict[str, np.ndarray]:
    return record()


def test_the_trace_covers_every_api(replay):
    recorded = set(np.load(TRACE).files)
    assert recorded == set(replay), sorted(recorded ^ set(replay))
    for prefix in ("v0_parallel", "v0_gym", "v0_vector", "v1_parallel", "v1_gym", "v1_vector",
                   "harness_v0", "harness_v1", "pretrained"):  # fmt: skip
        assert any(k.startswith(prefix + "/") for k in recorded), prefix


def test_every_api_replays_its_trace(replay):
    trace = np.load(TRACE)
    for key in trace.files:
        want, got = trace[key], replay[key]
        assert want.shape == got.shape and want.dtype == got.dtype, key
        if want.dtype.kind == "f":
            # numpy's float64 transcendentals may differ in the last bit between CPUs
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, err_msg=key)
        else:
            np.testing.assert_array_equal(got, want, err_msg=key)
