"""PX4's rules over the vehicle model, stepped by hand with an explicit ``now``."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest

from swarm_agent.sim.models import CommandRejected, Mode, VehicleArrayModel, VehicleLimits
from swarm_agent.sim.px4_rules import (
    BATTERY_DRAIN_AIR_PCT_S,
    BATTERY_DRAIN_IDLE_PCT_S,
    Px4Rules,
    TemporarilyRejected,
    battery_warning,
    check_params,
)

DT = 0.02
Vec3 = tuple[float, float, float]
FAST = VehicleLimits(takeoff_speed_mps=3.0, land_speed_mps=3.0)


class Sim:
    """Px4Rules over a model, stepped in 20 ms ticks; ``events`` as ``(t, i, name)``."""

    def __init__(self, px4: Px4Rules) -> None:
        self.px4 = px4
        self.t = 0.0
        self.events: list[tuple[float, int, str]] = []

    def run(
        self,
        seconds: float,
        setpoint: Vec3 | None = None,
        rate_hz: float = 10.0,
        *,
        others: Mapping[int, Vec3] | None = None,
    ) -> None:
        """``seconds`` of steps, streaming ``setpoint`` to vehicle 0 (and ``others``)."""
        every = round(1.0 / (rate_hz * DT))
        streams = {**({0: setpoint} if setpoint is not None else {}), **(others or {})}
        for k in range(round(seconds / DT)):
            if k % every == 0:
                for i, sp in streams.items():
                    self.px4.setpoint(i, self.t, sp, 2.0)
            self.t = round(self.t + DT, 9)
            self.events += [(self.t, j, e) for j, e in self.px4.step(self.t, DT)]

    def names(self) -> list[str]:
        return [e for _, _, e in self.events]


def on_ground(n: int = 1, **params: float) -> Sim:
    m = VehicleArrayModel([(10.0 * k, 0.0, 0.0) for k in range(n)], FAST, rng=rng())
    return Sim(Px4Rules(m, params))


def hovering(n: int = 1, alt: float = 5.0, **params: float) -> Sim:
    """Armed and holding at ``alt`` after a take-off through the rules."""
    sim = on_ground(n, **params)
    for i in range(n):
        sim.px4.arm(i, 0.0)
        sim.px4.takeoff(i, alt, 0.0)
    while not all(sim.px4.flight_mode(i) == "HOLD" for i in range(n)):
        sim.run(0.1)
        assert sim.t < 20
    sim.events.clear()
    return sim


def rng() -> np.random.Generator:
    return np.random.default_rng(0)


# -- offboard --------------------------------------------------------------------------
def test_offboard_needs_arming_and_a_second_of_setpoints_above_2_hz() -> None:
    sim = on_ground()
    px4 = sim.px4
    sim.run(1.5, setpoint=(0.0, 0.0, -5.0))
    with pytest.raises(TemporarilyRejected, match="not armed"):
        px4.start_offboard(0, sim.t)
    sim = hovering()
    px4 = sim.px4
    sp = (10.0, 0.0, -5.0)
    with pytest.raises(TemporarilyRejected, match="setpoint stream"):
        px4.start_offboard(0, sim.t)
    px4.setpoint(0, sim.t, sp, 2.0)
    with pytest.raises(TemporarilyRejected):  # one setpoint is not a stream
        px4.start_offboard(0, sim.t)
    sim.run(1.6, setpoint=sp, rate_hz=2.0)  # 2 Hz is not more than 2 Hz
    assert not px4.stream_ok(0, sim.t)
    sim.run(1.0, setpoint=sp)
    px4.start_offboard(0, sim.t)
    assert px4.flight_mode(0) == "OFFBOARD"


def test_a_gap_longer_than_com_of_loss_t_restarts_the_stream() -> None:
    sim = hovering()
    sp = (10.0, 0.0, -5.0)
    sim.run(2.0, setpoint=sp)
    assert sim.px4.stream_ok(0, sim.t)
    sim.run(1.1)
    assert not sim.px4.stream_ok(0, sim.t)
    sim.run(0.5, setpoint=sp)
    assert not sim.px4.stream_ok(0, sim.t)  # a new stream, half a second old
    sim.run(0.6, setpoint=sp)
    assert sim.px4.stream_ok(0, sim.t)


def test_offboard_loss_holds_after_com_of_loss_t_at_that_step() -> None:
    sim = hovering(2)
    px4 = sim.px4
    sp, other = (20.0, 0.0, -5.0), {1: (30.0, 0.0, -5.0)}
    sim.run(1.2, setpoint=sp, others=other)
    px4.start_offboard(0, sim.t)
    px4.start_offboard(1, sim.t)
    last = sim.t
    px4.setpoint(0, last, sp, 2.0)
    px4.setpoint(1, last, other[1], 2.0)
    for _ in range(70):
        sim.run(DT)
        px4.setpoint(1, sim.t, other[1], 2.0)  # vehicle 1 streams on
    lost = [(t, i) for t, i, e in sim.events if e == "offboard_lost"]
    # The first step on which the setpoint is older than 1 s (50 steps of 20 ms add
    # up to a hair more than 1.0).
    assert lost == [(pytest.approx(last + 50 * DT), 0)]
    assert px4.flight_mode(0) == "HOLD" and px4.flight_mode(1) == "OFFBOARD"
    speed = math.hypot(*px4.model.vel[0, :2])
    sim.run(4.0, others=other)
    assert math.hypot(*px4.model.vel[0, :2]) < min(speed, 0.05)  # it braked and holds


def test_com_of_loss_t_is_obeyed_and_checked() -> None:
    sim = hovering(COM_OF_LOSS_T=0.5)
    sim.run(1.2, setpoint=(0.0, 5.0, -5.0))
    sim.px4.start_offboard(0, sim.t)
    sim.run(0.5)
    assert sim.px4.flight_mode(0) == "HOLD"
    with pytest.raises(ValueError, match="COM_OF_LOSS_T"):
        sim.px4.set_param("COM_OF_LOSS_T", 0.0)


# -- hold, take-off, landing -------------------------------------------------------------
def test_boot_mode_hold_and_a_chosen_hold_shows_its_name() -> None:
    sim = on_ground()
    assert sim.px4.flight_modes() == ("HOLD",)
    sim.px4.hold(0, 0.0, "POSCTL")  # on the ground: stays there
    assert sim.px4.model.mode[0] == Mode.GROUND and sim.px4.flight_mode(0) == "POSCTL"
    sim = hovering()
    sim.run(1.2, setpoint=(10.0, 0.0, -5.0))
    sim.px4.start_offboard(0, sim.t)
    sim.px4.hold(0, sim.t, "POSCTL")
    sim.run(2.0)
    assert sim.px4.flight_mode(0) == "POSCTL"
    assert "offboard_lost" not in sim.names()  # chosen, not a failsafe


def test_takeoff_needs_arming_and_ends_in_hold() -> None:
    sim = on_ground()
    px4 = sim.px4
    with pytest.raises(CommandRejected, match="not armed"):
        px4.takeoff(0, 5.0, 0.0)
    px4.arm(0, 0.0)
    px4.takeoff(0, 5.0, 0.0)
    assert px4.flight_mode(0) == "TAKEOFF" and px4.landed_state(0) == "TAKING_OFF"
    sim.run(0.9)
    assert px4.model.pos[0, 2] == 0.0  # spooling up
    while px4.flight_mode(0) == "TAKEOFF":
        sim.run(DT)
        assert sim.t < 10
    assert sim.names() == ["takeoff_done"]
    assert abs(px4.model.pos[0, 2] + 5.0) < 0.2 and math.dist(px4.model.vel[0], (0, 0, 0)) < 0.2
    assert px4.landed_state(0) == "IN_AIR"


def test_land_touches_down_after_the_land_detector_then_auto_disarms() -> None:
    sim = hovering(alt=2.0)
    px4 = sim.px4
    with pytest.raises(CommandRejected, match="disarm in flight"):
        px4.disarm(0, sim.t)
    px4.land(0, sim.t)
    assert px4.flight_mode(0) == "LAND" and px4.landed_state(0) == "LANDING"
    while px4.model.pos[0, 2] < 0.0:
        sim.run(DT)
    down_s = sim.t
    while px4.model.mode[0] == Mode.LAND:
        sim.run(DT)
    landed_s = sim.t
    # LAND until it has been on the ground for land_detect_s (1 s).
    assert landed_s - down_s == pytest.approx(1.0, abs=DT + 1e-9)
    assert np.all(px4.model.vel[0] == 0.0)
    assert px4.flight_mode(0) == "LAND" and px4.landed_state(0) == "ON_GROUND"
    assert px4.model.armed[0]
    with pytest.raises(CommandRejected, match="on the ground"):
        px4.land(0, sim.t)
    sim.run(2.0)
    assert not px4.model.armed[0]
    disarmed = [t for t, _, e in sim.events if e == "auto_disarm_landed"]
    assert disarmed == [pytest.approx(landed_s + 2.0)]  # COM_DISARM_LAND
    px4.disarm(0, sim.t)  # harmless
    px4.arm(0, sim.t)  # armed again on the ground: the pre-flight time-out applies
    sim.run(9.9)
    assert px4.model.armed[0]
    sim.run(0.2)
    assert not px4.model.armed[0] and sim.names()[-1] == "auto_disarm_preflight"


def test_auto_disarm_after_landing_can_be_switched_off() -> None:
    sim = hovering(alt=1.0, COM_DISARM_LAND=-1.0)
    sim.px4.land(0, sim.t)
    sim.run(6.0)
    assert "landed" in sim.names() and sim.px4.model.armed[0]


def test_preflight_auto_disarm_unless_it_took_off() -> None:
    sim = on_ground(2, COM_DISARM_PRFLT=1.0)
    px4 = sim.px4
    px4.arm(0, 0.0)
    px4.arm(1, 0.0)
    px4.takeoff(1, 5.0, 0.0)
    sim.run(0.98)
    assert px4.model.armed[0]
    sim.run(0.04)
    assert not px4.model.armed[0] and px4.model.armed[1]
    assert [(i, e) for _, i, e in sim.events] == [(0, "auto_disarm_preflight")]


# -- battery ---------------------------------------------------------------------------
def test_battery_drains_in_the_air_more_than_armed_on_the_ground() -> None:
    sim = on_ground(3)
    px4 = sim.px4
    px4.arm(1, 0.0)
    px4.arm(2, 0.0)
    px4.takeoff(2, 5.0, 0.0)
    sim.run(1.0)  # vehicle 2 still spooling up: on the ground
    sim.run(4.0)
    used = 100.0 - px4.battery_pct
    assert used[0] == 0.0
    assert used[1] == pytest.approx(5.0 * BATTERY_DRAIN_IDLE_PCT_S)
    in_air_s = (used[2] - 5.0 * BATTERY_DRAIN_IDLE_PCT_S) / (
        BATTERY_DRAIN_AIR_PCT_S - BATTERY_DRAIN_IDLE_PCT_S
    )
    assert 3.5 < in_air_s < 4.0


def test_battery_warning_levels_are_px4s_thresholds() -> None:
    params = check_params({})
    levels = battery_warning(np.array([100.0, 15.0, 14.9, 7.0, 6.9, 5.0, 4.9, 0.0]), params)
    assert levels.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]


def test_low_battery_warns_only_by_default() -> None:
    sim = hovering()
    sim.px4.set_battery(0, 7.02)
    sim.run(1.0)
    assert sim.names() == ["battery_low", "battery_critical"]
    assert sim.px4.flight_mode(0) == "HOLD" and sim.px4.model.in_air()[0]


def test_low_battery_action_land_holds_com_fail_act_t_then_lands() -> None:
    sim = hovering(COM_LOW_BAT_ACT=2, COM_FAIL_ACT_T=2.0)
    sim.px4.set_battery(0, 7.12)
    sim.run(1.2, setpoint=(10.0, 0.0, -5.0))
    assert sim.names() == ["battery_low"]
    sim.px4.start_offboard(0, sim.t)
    sim.run(0.4, setpoint=(10.0, 0.0, -5.0))
    assert sim.names() == ["battery_low", "battery_critical", "battery_failsafe"]
    failsafe_s = sim.events[-1][0]
    assert sim.px4.flight_mode(0) == "HOLD"
    sim.run(2.5, setpoint=(10.0, 0.0, -5.0))
    land = [t for t, _, e in sim.events if e == "battery_land"]
    assert land == [pytest.approx(failsafe_s + 2.0)]
    assert sim.px4.flight_mode(0) == "LAND"


def test_no_battery_action_for_a_level_it_was_armed_at() -> None:
    m = VehicleArrayModel([(0.0, 0.0, 0.0)], FAST, rng=rng())
    sim = Sim(Px4Rules(m, {"COM_LOW_BAT_ACT": 2, "COM_FAIL_ACT_T": 0.0}, battery_pct=6.0))
    sim.px4.arm(0, 0.0)  # at CRITICAL already
    sim.px4.takeoff(0, 5.0, 0.0)
    sim.run(3.0)
    assert sim.names() == [] and sim.px4.flight_mode(0) == "TAKEOFF"
    sim.px4.set_battery(0, 5.01)  # reaches EMERGENCY, worse than at arming
    sim.run(0.5)
    assert sim.names() == ["battery_emergency", "battery_failsafe", "battery_land"]
    assert sim.px4.flight_mode(0) == "LAND"


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"COM_FOO": 1.0}, "COM_FOO"),
        ({"COM_LOW_BAT_ACT": 3.0}, "COM_LOW_BAT_ACT"),
        ({"COM_FAIL_ACT_T": -1.0}, "COM_FAIL_ACT_T"),
        ({"BAT_CRIT_THR": 0.2}, "BAT_CRIT_THR"),
        ({"COM_DISARM_LAND": math.nan}, "COM_DISARM_LAND"),
    ],
)
def test_bad_params_are_named(params: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        check_params(params)
