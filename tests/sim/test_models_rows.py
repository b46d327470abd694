"""The vehicle model's two ways of stepping: row by row in floats (few vehicles) and
all at once in arrays (many) fly the same control laws (under the same PX4 rules)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

import swarm_agent.sim.models as models
from swarm_agent.sim.models import (
    Mode,
    VehicleArrayModel,
    VehicleLimits,
)
from swarm_agent.sim.px4_rules import Px4Rules

DT = 0.02


def fly(monkeypatch: pytest.MonkeyPatch, rows: bool, seed: int) -> npt.NDArray[np.float64]:
    """Take-off, offboard legs with changing setpoints, a lost stream (failsafe HOLD),
    landing; returns position, velocity, acceleration and mode per step."""
    monkeypatch.setattr(models, "SCALAR_MAX_VEHICLES", 100 if rows else 0)
    rng = np.random.default_rng(seed)
    n = 5
    start = np.c_[rng.uniform(-20.0, 20.0, (n, 2)), np.zeros(n)]
    limits = [
        VehicleLimits(
            max_accel_mps2=float(rng.uniform(1.5, 3.0)), jerk_mps3=float(rng.uniform(1.5, 4.0))
        )
        for _ in range(n)
    ]
    m = VehicleArrayModel(start, limits, rng=np.random.default_rng(seed))
    px4 = Px4Rules(m)
    offset = rng.normal(size=(n, 3)) * 0.5
    flying = range(n - 1)  # the last one stays on the ground
    for i in flying:
        px4.arm(i, 0.0)
        px4.takeoff(i, 10.0, 0.0)
    trace = []
    for k in range(3000):
        t = k * DT
        if k == 500 or (500 < k < 1800 and k % 200 == 0):
            for i in flying:
                sp = (float(rng.uniform(-30, 30)), float(rng.uniform(-30, 30)), -10.0)
                px4.setpoint(i, t, sp, float(rng.uniform(0.5, 3.5)))
                if k == 500:
                    m.start_offboard(i)  # straight in: the stream rule is not tested here
        elif 500 < k < 1800 and k % 5 == 0:
            px4.setpoint_age[: n - 1] = 0.0  # the stream goes on, then stops at 1800
        if k == 2100:
            for i in flying:
                px4.land(i, t)
        px4.step(t + DT, DT, offset)
        trace.append(np.c_[m.pos, m.vel, m.acc, m.mode])
    return np.array(trace)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_and_arrays_fly_the_same(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    rows = fly(monkeypatch, True, seed)
    arrays = fly(monkeypatch, False, seed)
    assert np.array_equal(rows[..., 9], arrays[..., 9])  # the same modes at the same steps
    assert set(rows[-1, :4, 9]) == {Mode.GROUND}  # all of it happened: they landed again
    assert np.abs(rows[..., :9] - arrays[..., :9]).max() < 1e-6
