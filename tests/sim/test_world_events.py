"""The world's shortcuts: mode-change notifications instead of polling, and its own
NED → geodetic conversion, which must equal pymap3d's."""

from __future__ import annotations

import asyncio

import numpy as np
import pymap3d
import pytest

from swarm_agent.sim.models import Mode
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import NedToGeodetic, SimWorld
from swarm_agent.vehicles.base import VehicleError

ORIGIN = (47.397742, 8.545594, 488.0)


@pytest.mark.parametrize(
    "origin", [ORIGIN, (-33.9, 151.2, -25.0), (10.0, -179.9, 5.0), (89.5, 20.0, 0.0)]
)
def test_ned_to_geodetic_equals_pymap3d(origin: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(0)
    ned = rng.normal(size=(300, 3)) * (500.0, 500.0, 20.0)
    lat, lon, alt = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], *origin)
    expected = np.stack([lat, lon, alt], axis=1)
    assert np.array_equal(NedToGeodetic(*origin)(ned), expected)


def test_mode_change_fires_at_the_step_that_changes_the_mode() -> None:
    world = SimWorld(2, ORIGIN, seed=0, gps="ideal")

    async def main() -> tuple[list[tuple[int, int, float, float]], bool, bool]:
        loop = asyncio.get_running_loop()
        physics = asyncio.create_task(world.run())
        world.vehicles.arm(0)
        world.vehicles.takeoff(0, 5.0)
        other = world.mode_change(1)  # vehicle 1 stays on the ground
        changes = []
        while (before := int(world.vehicles.mode[0])) != Mode.HOLD:
            await world.mode_change(0)
            changes.append((before, int(world.vehicles.mode[0]), loop.time(), world.time_s))
        pending = not other.done()
        physics.cancel()
        await asyncio.gather(physics, return_exceptions=True)
        return changes, pending, other.done()  # the world stopping wakes everyone

    changes, pending_while_running, woken_at_stop = run_virtual(main())
    assert [(old, new) for old, new, _, _ in changes] == [(Mode.TAKEOFF, Mode.HOLD)]
    _, _, woke_s, step_s = changes[0]
    assert woke_s == pytest.approx(step_s, abs=1e-9)  # at the very step, not later
    assert woke_s > 4.0  # spool-up and a 5 m climb at 1.5 m/s
    assert pending_while_running and woken_at_stop


def test_takeoff_and_landing_fail_when_the_link_dies_meanwhile() -> None:
    world = SimWorld(1, ORIGIN, seed=0, gps="ideal")
    vehicle = world.vehicle(0)

    async def main() -> str:
        physics = asyncio.create_task(world.run())
        await vehicle.connect()
        await vehicle.wait_ready(5.0)
        await vehicle.arm()
        asyncio.get_running_loop().call_later(2.0, world.kill_link, 0)
        try:
            await asyncio.wait_for(vehicle.takeoff(10.0), 30.0)
        except VehicleError as exc:
            return str(exc)
        finally:
            physics.cancel()
        return "no error"

    assert "link" in run_virtual(main())
