"""The pure simulator models: vehicle dynamics, GPS receiver, radio loss."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarm_agent.sim.models as models
from swarm_agent.sim.models import (
    CommandRejected,
    GpsArrayModel,
    GpsParams,
    Mode,
    RadioLossModel,
    VehicleArrayModel,
    VehicleLimits,
    braking_speed,
    stopping_distance,
    stopping_distance_from,
)
from swarm_agent.sim.px4_rules import Px4Rules

DT = 0.02
A_MAX = 2.29
JERK = 2.09
ALT = 10.0


def spec_braking_distance(v0: float, a: float = A_MAX, j: float = JERK) -> float:
    """SPEC §4: the planner's braking distance (deceleration ramped up, then held)."""
    t1 = a / j
    v1 = v0 - a * a / (2 * j)
    if v1 > 0:
        return v0 * t1 - j * t1**3 / 6 + v1 * v1 / (2 * a)
    t = math.sqrt(2 * v0 / j)
    return 2.0 / 3.0 * v0 * t


def hovering(n: int = 1, positions: list[tuple[float, float]] | None = None) -> VehicleArrayModel:
    """Vehicles hovering at ALT, in HOLD, armed."""
    pts = positions or [(0.0, 10.0 * k) for k in range(n)]
    m = VehicleArrayModel([(p[0], p[1], -ALT) for p in pts], rng=np.random.default_rng(0))
    for i in range(m.n):
        m.armed[i] = True
        m.mode[i] = Mode.HOLD
        m.hold_point[i] = (pts[i][0], pts[i][1], -ALT)
    return m


class Flight:
    """Trace of one flight: per-step time, position, velocity, acceleration."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.pos: list[np.ndarray] = []
        self.vel: list[np.ndarray] = []
        self.acc: list[np.ndarray] = []

    def record(self, m: VehicleArrayModel, t: float, i: int = 0) -> None:
        self.t.append(t)
        self.pos.append(m.pos[i].copy())
        self.vel.append(m.vel[i].copy())
        self.acc.append(m.acc[i].copy())

    def max_horizontal_accel(self) -> float:
        return max(float(np.hypot(a[0], a[1])) for a in self.acc)

    def max_horizontal_jerk(self) -> float:
        acc = np.array([a[:2] for a in self.acc])
        return float(np.max(np.hypot(*np.diff(acc, axis=0).T)) / DT)


def fly_leg(
    distance: float, speed: float, heading_rad: float, planner_period: float = 0.1
) -> tuple[float, float, Flight]:
    """Fly one leg the way the planner does (SPEC §3.9): a waypoint ``flight_step``
    ahead — braking distance plus one planner period of travel, capped at the goal —
    re-sent every planner tick. Returns (time to within 1 m of the goal, overshoot
    beyond the goal along the leg, trace)."""
    m = hovering()
    goal = distance * np.array([math.cos(heading_rad), math.sin(heading_rad)])
    direction = goal / distance
    flight_step = spec_braking_distance(speed) + speed * planner_period
    ticks_per_plan = round(planner_period / DT)
    flight = Flight()
    t_arrive = math.nan
    overshoot = 0.0
    for k in range(int(120 / DT)):
        if k % ticks_per_plan == 0:
            p = m.pos[0, :2]
            to_goal = goal - p
            d = float(np.hypot(*to_goal))
            wp = p + to_goal / max(d, 1e-9) * min(flight_step, d)
            m.set_setpoint(0, (wp[0], wp[1], -ALT), speed)
            if k == 0:
                m.start_offboard(0)
        m.step(DT)
        t = (k + 1) * DT
        flight.record(m, t)
        p = m.pos[0, :2]
        overshoot = max(overshoot, float(np.dot(p, direction)) - distance)
        if math.isnan(t_arrive) and np.hypot(*(goal - p)) < 1.0:
            t_arrive = t
        if not math.isnan(t_arrive) and t > t_arrive + 8.0:
            break
    return t_arrive, overshoot, flight


CALIBRATION = [
    (d, v, heading)
    for d, heading in ((40.0, 0.0), (20.0, 2.1), (28.28, math.pi / 4))
    for v in (1.0, 2.0, 3.0)
]


@pytest.mark.parametrize(("distance", "speed", "heading"), CALIBRATION)
def test_mission_time_matches_the_trapezoid_within_8_percent(
    distance: float, speed: float, heading: float
) -> None:
    ideal = distance / speed + speed / A_MAX
    t_arrive, overshoot, flight = fly_leg(distance, speed, heading)
    assert abs(t_arrive / ideal - 1.0) < 0.08, (t_arrive, ideal)
    assert overshoot < 0.05
    assert flight.max_horizontal_accel() <= A_MAX + 1e-9
    assert flight.max_horizontal_jerk() <= JERK + 1e-6
    peak = max(float(np.hypot(v[0], v[1])) for v in flight.vel)
    assert speed * 0.95 < peak <= speed + 0.01


@pytest.mark.parametrize("speed", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("distance", [0.3, 1.0, 3.0, 10.0])
def test_fixed_setpoint_is_reached_without_overshoot_or_oscillation(
    speed: float, distance: float
) -> None:
    m = hovering()
    m.set_setpoint(0, (distance, 0.0, -ALT), speed)
    m.start_offboard(0)
    xs, vs = [], []
    for _ in range(int(20 / DT)):
        m.set_setpoint(0, (distance, 0.0, -ALT), speed)
        m.step(DT)
        xs.append(m.pos[0, 0])
        vs.append(m.vel[0, 0])
    assert max(xs) - distance < 0.02
    assert min(vs) > -0.02  # never moves back: no oscillation
    assert abs(xs[-1] - distance) < 0.01
    assert abs(m.pos[0, 1]) < 1e-9 and abs(m.pos[0, 2] + ALT) < 1e-6


def test_turning_keeps_acceleration_and_jerk_limits() -> None:
    m = hovering()
    corners = [np.array([20.0, 0.0]), np.array([20.0, 20.0]), np.array([0.0, 0.0])]
    leg = 0
    flight = Flight()
    m.set_setpoint(0, (0.0, 0.0, -ALT), 3.0)
    m.start_offboard(0)
    step = spec_braking_distance(3.0) + 0.3
    for k in range(int(60 / DT)):
        if k % 5 == 0:
            p = m.pos[0, :2]
            to = corners[leg] - p
            d = float(np.hypot(*to))
            if d < 1.0 and leg < len(corners) - 1:
                leg += 1
                to = corners[leg] - p
                d = float(np.hypot(*to))
            wp = p + to / max(d, 1e-9) * min(step, d)
            m.set_setpoint(0, (wp[0], wp[1], -ALT), 3.0)
        m.step(DT)
        flight.record(m, k * DT)
    assert flight.max_horizontal_accel() <= A_MAX + 1e-9
    assert flight.max_horizontal_jerk() <= JERK + 1e-6
    assert np.hypot(*m.pos[0, :2]) < 0.02
    assert max(float(np.hypot(v[0], v[1])) for v in flight.vel) <= 3.0 + 0.01


def test_speed_setpoint_is_capped_at_the_peak_speed() -> None:
    m = hovering()
    m.set_setpoint(0, (500.0, 0.0, -ALT), 10.0)
    m.start_offboard(0)
    for _ in range(int(15 / DT)):
        m.set_setpoint(0, (500.0, 0.0, -ALT), 10.0)
        m.step(DT)
    assert m.vel[0, 0] == pytest.approx(VehicleLimits().peak_speed_mps, abs=0.01)


def test_takeoff_and_landing_take_realistic_time() -> None:
    """Timed from the command to the mode PX4's rules end it with."""
    m = VehicleArrayModel([(0.0, 0.0, 0.0)], rng=np.random.default_rng(0))
    px4 = Px4Rules(m)
    px4.arm(0, 0.0)
    px4.takeoff(0, ALT, 0.0)
    t = 0.0
    while m.mode[0] == Mode.TAKEOFF:
        t += DT
        px4.step(t, DT)
        assert t < 30
        assert -m.vel[0, 2] <= VehicleLimits().takeoff_speed_mps + 1e-9
    # 1 s spool-up + 10 m at 1.5 m/s + the slow final approach.
    assert 7.5 < t < 12.0
    assert m.mode[0] == Mode.HOLD
    assert abs(m.pos[0, 2] + ALT) < 0.2
    assert m.in_air()[0]

    px4.land(0, t)
    t0 = t
    while m.mode[0] == Mode.LAND:
        t += DT
        px4.step(t, DT)
        assert t - t0 < 30
        assert m.vel[0, 2] <= VehicleLimits().land_speed_mps + 1e-9
    # 10 m at 1 m/s plus the touch-down detection.
    assert 10.0 < t - t0 < 13.0
    assert m.mode[0] == Mode.GROUND and not m.in_air()[0]
    assert m.pos[0, 2] == 0.0
    assert np.all(m.vel[0] == 0.0) and np.all(m.acc[0] == 0.0)


def test_hold_brakes_to_a_stop_without_coming_back() -> None:
    m = hovering()
    m.set_setpoint(0, (200.0, 0.0, -ALT), 3.0)
    m.start_offboard(0)
    for _ in range(int(8 / DT)):
        m.set_setpoint(0, (200.0, 0.0, -ALT), 3.0)
        m.step(DT)
    x0 = m.pos[0, 0]
    m.hold(0)
    assert m.mode[0] == Mode.HOLD
    vs = []
    for _ in range(int(10 / DT)):
        m.step(DT)
        vs.append(m.vel[0, 0])
    assert min(vs) > -0.02
    travelled = m.pos[0, 0] - x0
    # Stopped about where a jerk-limited stop from 3 m/s ends (3.6 m), and stays.
    assert 3.0 < travelled < 5.0
    assert abs(m.vel[0, 0]) < 1e-3


@pytest.mark.parametrize(
    ("position", "speed"),
    [((math.nan, 0.0, -10.0), 1.0), ((1.0, 2.0), 1.0), ((0.0, 0.0, -10.0), 0.0)],
)
def test_bad_setpoints_are_rejected(position: tuple[float, ...], speed: float) -> None:
    m = hovering()
    with pytest.raises(CommandRejected):
        m.set_setpoint(0, position, speed)


def test_constant_wind_is_rejected_after_a_transient() -> None:
    m = VehicleArrayModel([(0.0, 0.0, -ALT)], rng=np.random.default_rng(0), wind_ne_mps=(5.0, 0.0))
    m.armed[0] = True
    m.mode[0] = Mode.HOLD
    m.hold_point[0] = (0.0, 0.0, -ALT)
    worst = 0.0
    for _ in range(int(30 / DT)):
        m.step(DT)
        worst = max(worst, float(np.hypot(*m.pos[0, :2])))
    assert 0.05 < worst < 1.5  # pushed, but not blown away
    assert np.hypot(*m.pos[0, :2]) < 0.05


def test_gusts_are_seeded() -> None:
    def run(seed: int) -> np.ndarray:
        m = VehicleArrayModel([(0.0, 0.0, -ALT)], rng=np.random.default_rng(seed), gust_std_mps=2.0)
        m.armed[0] = True
        m.mode[0] = Mode.HOLD
        m.hold_point[0] = (0.0, 0.0, -ALT)
        for _ in range(500):
            m.step(DT)
        return m.pos.copy()

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    assert np.hypot(*run(3)[0, :2]) > 1e-3


def test_vehicles_are_independent_rows() -> None:
    m = hovering(3)
    m.set_setpoint(1, (30.0, 10.0, -ALT), 2.0)
    m.start_offboard(1)
    for _ in range(int(5 / DT)):
        m.set_setpoint(1, (30.0, 10.0, -ALT), 2.0)
        m.step(DT)
    assert m.pos[1, 0] > 5.0
    assert np.allclose(m.pos[[0, 2], 0], 0.0)


def greedy_stop_distance(s: float, a_along: float, accel: float, jerk: float) -> float:
    """Stop numerically: release the deceleration just in time to end at v = 0,
    otherwise ramp it up to ``accel`` as fast as the jerk allows."""
    dt = 1e-4
    v, b, d = s, -a_along, 0.0
    while v > 1e-9:
        if b > 0 and v <= b * b / (2 * jerk):
            b = max(b - jerk * dt, 0.0)
        else:
            b = min(b + jerk * dt, accel)
        v -= b * dt
        d += max(v, 0.0) * dt
        if b == 0.0:
            break
    return d


@pytest.mark.parametrize(
    ("speed", "a_along"),
    [(3.0, 0.0), (3.0, 1.5), (3.0, -1.0), (1.0, 0.5), (2.0, -2.29), (0.5, 0.0)],
)
def test_stopping_distance_from_matches_a_numerical_stop(speed: float, a_along: float) -> None:
    a, j = np.array([A_MAX]), np.array([JERK])
    d = stopping_distance_from(np.array([speed]), np.array([a_along]), a, j)[0]
    assert d == pytest.approx(greedy_stop_distance(speed, a_along, A_MAX, JERK), abs=2e-3)


@pytest.mark.parametrize("speed", [0.3, 1.0, 2.0, 3.0, 4.0])
def test_stopping_distance_from_rest_is_the_full_s_curve(speed: float) -> None:
    a, j = np.array([A_MAX]), np.array([JERK])
    d = stopping_distance_from(np.array([speed]), np.array([0.0]), a, j)[0]
    assert d == pytest.approx(stopping_distance(np.array([speed]), a, j)[0], rel=1e-9)
    # A jerk-limited stop takes longer than the planner's (no release) distance.
    assert d >= spec_braking_distance(speed) - 1e-9
    # S-curve by hand: t = v/a + a/j at average speed v/2 (when v ≥ a²/j).
    if speed >= A_MAX**2 / JERK:
        assert d == pytest.approx(speed * (speed / A_MAX + A_MAX / JERK) / 2)


def test_braking_curve_is_consistent_with_the_stopping_distance() -> None:
    a, j = np.array([A_MAX]), np.array([JERK])
    for dist in (0.01, 0.1, 0.4, 1.0, 3.0, 10.0):
        v, slope = braking_speed(np.array([dist]), a, j)
        # From that speed, already braking at full deceleration, the stop takes dist.
        d_stop = stopping_distance_from(v, -a, a, j)[0]
        if dist > A_MAX**3 / (6 * JERK**2):
            assert d_stop == pytest.approx(dist, rel=1e-6)
        # Slope: a numerical derivative.
        v2, _ = braking_speed(np.array([dist * 1.0001]), a, j)
        assert slope[0] == pytest.approx((v2[0] - v[0]) / (dist * 1e-4), rel=1e-3)


# -- GPS ---------------------------------------------------------------------------------


def run_gps(
    n: int, seconds: float, hacc: float = 1.0
) -> tuple[GpsArrayModel, list[np.ndarray], list[float]]:
    gps = GpsArrayModel(n, rng=np.random.default_rng(42), hacc_m=hacc)
    true_pos = np.zeros((n, 3))
    true_vel = np.zeros((n, 3))
    errors: list[np.ndarray] = []
    intervals: list[float] = []
    last = np.full(n, math.nan)
    for k in range(int(seconds / DT)):
        fixed = gps.step(DT, true_pos, true_vel)
        idx = np.flatnonzero(fixed)
        intervals.extend((gps.fix_time[idx] - last[idx])[~np.isnan(last[idx])].tolist())
        last[idx] = gps.fix_time[idx]
        if k % 50 == 0:  # once a second
            errors.append(gps.fix_pos.copy())
    return gps, errors, intervals


def test_gps_error_statistics_and_update_intervals() -> None:
    gps, errors, intervals = run_gps(n=100, seconds=300.0, hacc=0.8)
    err = np.array(errors)  # (T, N, 3), truth is 0
    drms = math.sqrt(float(np.mean(err[:, :, 0] ** 2 + err[:, :, 1] ** 2)))
    assert drms == pytest.approx(0.8, rel=0.1)
    assert float(np.std(err[:, :, 2])) == pytest.approx(0.4, rel=0.15)
    # Time-correlated: errors one second apart are nearly the same.
    x = err[:, :, 0]
    lag1 = float(np.sum(x[1:] * x[:-1]) / np.sum(x * x))
    assert lag1 > 0.9
    # Update interval of SPEC §8 (measured 288.59 ± 35.75 ms).
    iv = np.array(intervals)
    assert iv.mean() == pytest.approx(0.28859, abs=0.005)
    assert iv.std() == pytest.approx(0.03575, abs=0.006)
    assert iv.min() >= 0.2 - 1e-9 and iv.max() <= 0.5 + DT
    # Independent phases: receivers do not all fix at the same step.
    assert len(np.unique(np.round(gps.fix_time, 6))) > 10
    assert np.all(gps.hacc == 0.8)


def test_gps_velocity_error_is_about_0_21_m_s() -> None:
    gps = GpsArrayModel(200, rng=np.random.default_rng(1), hacc_m=1.0)
    vel_err = []
    for k in range(int(20 / DT)):
        gps.step(DT, np.zeros((200, 3)), np.ones((200, 3)))
        if k % 25 == 0 and k * DT > 1.0:
            vel_err.append(gps.fix_vel[:, :2] - 1.0)
    assert float(np.std(np.array(vel_err))) == pytest.approx(0.21, rel=0.1)


def test_gps_reports_last_fix_dead_reckoned_between_fixes() -> None:
    gps = GpsArrayModel(1, rng=np.random.default_rng(0), hacc_m=1.0)
    pos = np.array([[10.0, 0.0, -5.0]])
    vel = np.array([[2.0, 0.0, 0.0]])
    while not gps.step(DT, pos, vel)[0]:
        pass
    fix_t = gps.fix_time[0]
    p0, v0 = gps.reported(0, fix_t)
    p1, v1 = gps.reported(0, fix_t + 0.1)
    assert np.allclose(p1, p0 + v0 * 0.1)
    assert np.array_equal(v0, v1)
    assert np.allclose(gps.reported_all(fix_t + 0.1)[0], p1)


def test_gps_reports_the_estimate_the_autopilot_flies_on() -> None:
    # Telemetry is the autopilot's estimate (as PX4 reports its EKF's), the same one its
    # position controller flies on: a planner placing a waypoint from telemetry places it
    # in the controller's frame, not 0.1-0.5 m off by the raw receiver's jitter.
    gps = GpsArrayModel(20, rng=np.random.default_rng(3), hacc_m=1.0)
    pos = np.zeros((20, 3))
    gaps = []
    for _ in range(int(30 / DT)):
        fixed = gps.step(DT, pos, np.zeros((20, 3)))
        idx = np.flatnonzero(fixed)
        gaps.extend(np.abs(gps.fix_pos[idx] - gps.offset[idx]).ravel().tolist())
        # Between fixes the raw error moves on; the estimate is low-passed.
    assert max(gaps) < 1e-12
    assert float(np.max(np.abs(gps.err - gps.offset))) > 0.01  # they do differ


@pytest.mark.parametrize("share", [0.0, 0.8])
def test_gps_common_share_correlates_receivers_and_keeps_their_accuracy(share: float) -> None:
    n = 200
    gps = GpsArrayModel(
        n, rng=np.random.default_rng(5), hacc_m=1.0, params=GpsParams(common_share=share)
    )
    errs = []
    for k in range(int(400 / DT)):
        gps.step(DT, np.zeros((n, 3)), np.zeros((n, 3)))
        if k % 250 == 0:
            errs.append(gps.err[:, :2].copy())
    e = np.array(errs)  # (T, N, 2)
    # Each receiver keeps its accuracy (DRMS = hacc) ...
    drms = math.sqrt(float(np.mean(np.sum(e**2, axis=2))))
    assert drms == pytest.approx(1.0, rel=0.15)
    # ... and two receivers' errors correlate by the common share.
    a, b = e[:, 0::2, 0].ravel(), e[:, 1::2, 0].ravel()
    corr = float(np.corrcoef(a, b)[0, 1])
    assert corr == pytest.approx(share, abs=0.1)


def test_gps_common_share_out_of_range_is_named() -> None:
    with pytest.raises(ValueError, match="common_share"):
        GpsParams(common_share=1.5)


def test_ideal_gps_is_exact_at_every_step() -> None:
    gps = GpsArrayModel(3, rng=np.random.default_rng(0), hacc_m=1.0, mode="ideal")
    pos = np.arange(9.0).reshape(3, 3)
    vel = np.ones((3, 3))
    assert np.all(gps.step(DT, pos, vel))
    assert np.array_equal(gps.fix_pos, pos)
    assert np.array_equal(gps.fix_vel, vel)
    assert np.all(gps.offset == 0.0) and np.all(gps.hacc == 0.0)


def test_gps_bad_mode_is_named() -> None:
    with pytest.raises(ValueError, match="gps"):
        GpsArrayModel(1, rng=np.random.default_rng(0), mode="perfect")


# -- radio loss ------------------------------------------------------------------------------


def test_xbee_loss_curve() -> None:
    m = RadioLossModel("xbee")
    p = m.loss_probability([0.0, 5.0, 10.0, 12.5, 15.0, 30.0, 60.0, 80.0, 100.0, 500.0])
    assert p[0] == p[1] == p[2] == 0.0
    assert p[3] == pytest.approx(0.05)
    assert p[4] == p[5] == p[6] == pytest.approx(0.10)
    assert 0.1 < p[7] < 1.0
    assert p[8] == p[9] == 1.0
    d = np.linspace(0, 150, 1501)
    assert np.all(np.diff(m.loss_probability(d)) >= 0)


def test_loss_kinds_and_delivery_rate() -> None:
    rng = np.random.default_rng(0)
    receivers = np.zeros((20000, 3))
    receivers[:, 0] = 30.0
    sender = np.zeros(3)
    assert RadioLossModel("none").delivered(sender, receivers, rng).all()
    assert not RadioLossModel(1.0).delivered(sender, receivers, rng).any()
    rate = RadioLossModel(0.25).delivered(sender, receivers, rng).mean()
    assert rate == pytest.approx(0.75, abs=0.02)
    rate = RadioLossModel("xbee").delivered(sender, receivers, rng).mean()
    assert rate == pytest.approx(0.90, abs=0.01)
    receivers[:, 0] = 3.0
    assert RadioLossModel("xbee").delivered(sender, receivers, rng).all()


def test_latency_is_within_jitter() -> None:
    m = RadioLossModel("none", latency_s=0.005, jitter_s=0.001)
    rng = np.random.default_rng(0)
    lat = np.array([m.latency(rng) for _ in range(2000)])
    assert lat.min() >= 0.004 and lat.max() <= 0.006
    assert lat.mean() == pytest.approx(0.005, abs=1e-4)


@pytest.mark.parametrize("loss", ["lots", -0.1, 1.5, math.nan, True])
def test_bad_packet_loss_is_named(loss: object) -> None:
    with pytest.raises(ValueError, match="packet_loss"):
        RadioLossModel(loss)  # type: ignore[arg-type]


def test_bad_limits_are_named() -> None:
    with pytest.raises(ValueError, match="jerk_mps3"):
        VehicleLimits(jerk_mps3=0.0)


@pytest.mark.parametrize("rows", [True, False])
def test_hold_stops_a_vehicle_circling_its_hold_point(
    monkeypatch: pytest.MonkeyPatch, rows: bool
) -> None:
    """The state of a limit cycle the model used to keep for ever (goal_area4 seed 14,
    UAV 4, never ending its take-off): 1.3 m from the hold point, 1.5 m/s across the
    line to it, the acceleration pointing at it. A position hold must stop on the point."""
    monkeypatch.setattr(models, "SCALAR_MAX_VEHICLES", 100 if rows else 0)
    m = VehicleArrayModel([(1.3, 0.0, -ALT)], rng=np.random.default_rng(0))
    m.armed[0] = True
    m.mode[0] = Mode.HOLD
    m.hold_point[0] = (0.0, 0.0, -ALT)
    m._set_rows(False)
    assert m._vel is not None and m._acc is not None
    m._vel[0] = (0.0, 1.5, 0.0)
    m._acc[0] = (-1.73, 0.0, 0.0)
    speeds, dists = [], []
    for _ in range(int(30 / DT)):
        m.step(DT)
        speeds.append(float(np.hypot(*m.vel[0, :2])))
        dists.append(float(np.hypot(*m.pos[0, :2])))
    assert max(speeds[-int(10 / DT) :]) < 0.02, max(speeds[-int(10 / DT) :])
    assert dists[-1] < 0.02, dists[-1]
    assert max(dists) < 4.0  # it brakes out of the circle, it does not fly off
