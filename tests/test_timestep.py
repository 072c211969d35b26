"""The physics step: the default against h = 1 ms (twin/app/timestep.py, docs/decisions.md)."""

from __future__ import annotations

import numpy as np
import pytest

from twin.app.timestep import (
    BAR_DEG,
    HRNN_PERIOD_S,
    _open_loop,
    markdown_table,
    study,
    timestep_params,
)
from twin.errors import InvalidInput
from twin.params import TwinParams

PARAMS = TwinParams()


def test_candidate_steps_keep_the_hrnn_period_and_must_divide_ts():
    for h, every in ((0.001, 5), (0.0025, 2), (0.005, 1), (0.01, 1)):
        p = timestep_params(PARAMS, h)
        assert p.sim.timestep_s == h and p.loop.hrnn_update_steps == every
    assert PARAMS.sim.timestep_s * PARAMS.loop.hrnn_update_steps == pytest.approx(HRNN_PERIOD_S)
    assert timestep_params(PARAMS, 0.005, 0.01).loop.hrnn_update_steps == 2
    assert timestep_params(PARAMS, 0.01, 0.005).loop.hrnn_update_steps == 1  # every step
    with pytest.raises(InvalidInput, match="not a multiple"):
        timestep_params(PARAMS, 0.0025, 0.006)
    with pytest.raises(InvalidInput, match="does not divide"):
        timestep_params(PARAMS, 0.003)
    with pytest.raises(InvalidInput, match="positive"):
        timestep_params(PARAMS, float("nan"))


def test_the_default_step_bends_like_1_ms_in_open_loop():
    """20 s of 75 % duty then cooling: within the bar of the 1 ms run, and the bar is not loose
    (10 ms, HRNN every 10 ms, leaves it)."""
    reference, _ = _open_loop(timestep_params(PARAMS, 0.001), 20.0)
    default, _ = _open_loop(PARAMS, 20.0)
    coarse, _ = _open_loop(timestep_params(PARAMS, 0.01), 20.0)
    assert np.linalg.norm(reference, axis=1).max() > 20.0  # it bends
    assert np.max(np.linalg.norm(default - reference, axis=1)) < BAR_DEG
    assert np.max(np.linalg.norm(coarse - reference, axis=1)) > BAR_DEG


WIND_UP_BAR_DEG = 0.35
"""The thesis PID's step (4.8, no anti-windup) against 1 ms: measured 0.319 deg at t = 4.0 s, as
the tip runs into the wound-up integrator's 11 deg overshoot (peak at 5.1 s), and 0.004 deg at the
end; the bar of the plant (0.3 deg) holds for the other cases (docs/decisions.md 2026-12-20, "`pid-thesis` is
(4.8) as written")."""


@pytest.mark.slow
@pytest.mark.long
def test_the_default_step_is_within_the_bar_of_1_ms_open_and_closed_loop():
    """Measured 0.083 / 0.215 / 0.319 / 0.130 deg (open loop, step pi, step pid-thesis, circle
    pid; docs/decisions.md 2026-12-20; 0.150 for pid-thesis with the conditional integration it
    had on 2026-12-17)."""
    rows = study(PARAMS, [PARAMS.sim.timestep_s], quick=True)
    assert len(rows) == 2 and rows[0]["timestep_ms"] == 1.0
    diffs = {k: v for k, v in rows[1].items() if k.endswith("_max_difference_deg")}
    assert len(diffs) == 4, diffs
    assert diffs.pop("step_pid-thesis_max_difference_deg") <= WIND_UP_BAR_DEG
    assert max(diffs.values()) <= BAR_DEG, diffs
    assert all(v == 0.0 for k, v in rows[0].items() if k.endswith("_max_difference_deg"))
    assert "| 2.5 | 2 | 5 |" in markdown_table(rows)
