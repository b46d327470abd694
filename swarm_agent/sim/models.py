"""Pure world models of the built-in simulator (SPEC §8): vehicles, GPS, radio loss.

Every model is a plain object stepped by an explicit ``dt``; none reads a clock,
sleeps or does I/O, and all randomness comes from a ``numpy.random.Generator``
passed in, so a seed fixes a run. State is held in numpy arrays, one row per
vehicle, so a step costs the same few array operations for 4 or 1000 vehicles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class Mode(IntEnum):
    """Flight mode of one simulated vehicle."""

    GROUND = 0
    """On the ground (armed or not); motors idle, no motion."""
    TAKEOFF = 1
    """Spooling up, then climbing to the take-off altitude; becomes HOLD there."""
    POSITION = 2
    """Offboard: flying to the streamed position setpoint at its speed limit."""
    HOLD = 3
    """Braking to a stop, then holding that position."""
    LAND = 4
    """Descending where it is; becomes GROUND once the touch-down is detected."""


#: Height above its ground from which a vehicle counts as in the air, m.
IN_AIR_M = 0.05

#: Up to this many vehicles a model steps them one by one in plain floats (a few µs
#: each); beyond, all at once in numpy arrays (≈150 array operations whatever N).
SCALAR_MAX_VEHICLES = 12

# Plain ints for the hot path (IntEnum attribute access is slow).
_GROUND, _TAKEOFF, _POSITION, _HOLD, _LAND = (int(m) for m in Mode)


class CommandRejected(Exception):
    """A vehicle model refused a command (the reason is the message)."""


@dataclass(frozen=True, slots=True)
class VehicleLimits:
    """Physical limits and autopilot tuning of one simulated multicopter (SPEC §8)."""

    max_accel_mps2: float = 2.29
    """Horizontal acceleration limit (measured 2.29 with the controller set to 2)."""
    jerk_mps3: float = 2.09
    """Horizontal jerk limit (measured 2.09 on UAVs 1–2)."""
    peak_speed_mps: float = 3.5
    """Ceiling on any speed setpoint (measured peak velocities 3.3–4.1 m/s)."""
    climb_mps: float = 1.5
    """Vertical speed limit upwards in position control."""
    descent_mps: float = 1.0
    """Vertical speed limit downwards in position control."""
    vertical_accel_mps2: float = 3.0
    """Vertical acceleration limit."""
    takeoff_speed_mps: float = 1.5
    """Climb rate during take-off (PX4 MPC_TKO_SPEED)."""
    land_speed_mps: float = 1.0
    """Descent rate during landing."""
    spool_up_s: float = 1.0
    """Time on the ground after a take-off command before the vehicle lifts."""
    land_detect_s: float = 1.0
    """Time on the ground after touch-down before the landing is declared."""

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"VehicleLimits.{name}: must be a finite number > 0, got {value}")


def stopping_distance(speed: FloatArray, accel: FloatArray, jerk: FloatArray) -> FloatArray:
    """Distance to stop from steady ``speed`` with a full S-curve (jerk up, hold, jerk down).

    Starting and ending with zero acceleration, so the vehicle really stands still at
    the end: ``v·(v/a + a/j)/2`` when ``v ≥ a²/j``, else ``v·sqrt(v/j)``.
    """
    v = np.maximum(speed, 0.0)
    full = v * (v / accel + accel / jerk) / 2.0
    short = v * np.sqrt(v / jerk)
    return np.asarray(np.where(v >= accel * accel / jerk, full, short), dtype=np.float64)


def braking_speed(
    dist: FloatArray, accel: FloatArray, jerk: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The fastest speed at ``dist`` from a stop that a vehicle braking at ``accel`` can have.

    This is the phase portrait of the end of a jerk-limited stop: deceleration
    ``accel`` held, then released to zero at ``jerk`` so that speed and acceleration
    reach zero together. Over the release (the last ``d_r = a³/(6j²)`` metres),
    ``v = j·τ²/2`` with ``τ = cbrt(6·d/j)`` the time to go; before it,
    ``v = sqrt(v_r² + 2·a·(d − d_r))`` with ``v_r = a²/(2j)``.

    Returns ``(v, dv/dd)``; the slope feeds the acceleration feed-forward that keeps
    a braking vehicle on the curve instead of lagging behind it.
    """
    v_r = accel * accel / (2.0 * jerk)
    d_r = v_r * accel / (3.0 * jerk)
    return _braking_speed_pre(dist, accel, jerk, d_r, v_r * v_r, 2.0 * accel)


def stopping_distance_from(
    speed: FloatArray, accel_along: FloatArray, accel: FloatArray, jerk: FloatArray
) -> FloatArray:
    """Distance to stop from ``speed`` when already accelerating at ``accel_along``.

    The time-optimal jerk-limited stop: deceleration ramps from its current value
    ``b = −accel_along`` to a peak ``p ≤ accel`` at ``jerk`` (``t1 = (p − b)/j``), is
    held, and is released to zero at ``jerk`` just as the speed reaches zero. The
    speed lost is ``(p² − b²)/(2j) + p·t_hold + p²/(2j)``; the distance is
    ``s·t1 − b·t1²/2 − j·t1³/6`` (ramp) ``+ (s1² − s2²)/(2p)`` (hold, from
    ``s1 = s − (p² − b²)/(2j)`` down to ``s2 = p²/(2j)``) ``+ p³/(6j²)`` (release).
    A vehicle already braking harder than needed counts as releasing at once.
    Zero for vehicles not approaching (``speed ≤ 0``).
    """
    return _stopping_distance_from_pre(
        speed, accel_along, accel, jerk, 0.5 / jerk, 2.0 * accel * accel
    )


def _braking_speed_pre(
    dist: FloatArray,
    accel: FloatArray,
    jerk: FloatArray,
    d_r: FloatArray,
    v_r2: FloatArray,
    two_a: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``braking_speed`` with the terms that depend only on the limits given:
    ``d_r = v_r·a/(3j)``, ``v_r²`` (``v_r = a²/(2j)``) and ``2a``."""
    d = np.maximum(dist, 1e-12)
    release = d <= d_r
    v_held = np.sqrt(v_r2 + two_a * np.maximum(d - d_r, 0.0))
    slope_held = accel / np.maximum(v_held, 1e-12)
    if not release.any():
        return v_held, slope_held
    tau = np.cbrt(6.0 * d / jerk)
    v = np.where(release, 0.5 * jerk * tau * tau, v_held)
    slope = np.where(release, 2.0 / tau, slope_held)
    return np.asarray(v), np.asarray(slope)


def _stopping_distance_from_pre(
    speed: FloatArray,
    accel_along: FloatArray,
    accel: FloatArray,
    jerk: FloatArray,
    inv_2j: FloatArray,
    two_a2: FloatArray,
) -> FloatArray:
    """``stopping_distance_from`` with the terms that depend only on the limits given:
    ``inv_2j = 1/(2j)`` and ``two_a2 = 2a²``."""
    s = np.maximum(speed, 0.0)
    b = np.minimum(-accel_along, accel)
    b2 = b * b
    p_short = np.sqrt(np.maximum(jerk * s + 0.5 * b2, 0.0))
    p = np.maximum(np.where(s >= (two_a2 - b2) * inv_2j, accel, p_short), b)
    p = np.maximum(p, 1e-9)
    p2 = p * p
    t1 = (p - b) / jerk
    s1 = s - (p2 - b2) * inv_2j
    s2 = p2 * inv_2j
    d = t1 * (s - t1 * (0.5 * b + jerk * t1 / 6.0)) + (s1 * s1 - s2 * s2) / (2.0 * p)
    d += p2 * p * inv_2j * inv_2j * (2.0 / 3.0)
    return np.asarray(np.where(speed > 0.0, np.maximum(d, 0.0), 0.0))


def _late_to_brake(
    s: float, b: float, dist: float, a_max: float, j_stop: float, inv_2j: float, two_a2: float
) -> bool:
    """``stopping_distance_from(s, −b, a_max, j_stop) >= dist`` in plain floats, for s > 0."""
    if a_max < b:
        b = a_max
    b2 = b * b
    if s >= (two_a2 - b2) * inv_2j:
        pk = a_max
    else:
        pk = j_stop * s + 0.5 * b2
        pk = math.sqrt(0.0 if 0.0 > pk else pk)
    if b > pk:
        pk = b
    if 1e-9 > pk:
        pk = 1e-9
    pk2 = pk * pk
    t1 = (pk - b) / j_stop
    s1 = s - (pk2 - b2) * inv_2j
    s2 = pk2 * inv_2j
    d = t1 * (s - t1 * (0.5 * b + j_stop * t1 / 6.0)) + (s1 * s1 - s2 * s2) / (2.0 * pk)
    d += pk2 * pk * inv_2j * inv_2j * (2.0 / 3.0)
    return (0.0 if 0.0 > d else d) >= dist


def _limit_norm(vec: FloatArray, limit: FloatArray) -> FloatArray:
    """Scale the rows of ``vec`` down so that none is longer than ``limit``."""
    norm = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    scale = np.minimum(1.0, limit / np.maximum(norm, 1e-12))
    return vec * scale[:, None]


def _checked_limits(
    pos: FloatArray,
    limits: VehicleLimits | Sequence[VehicleLimits],
    gust_std_mps: float,
    gust_tau_s: float,
    drag_per_s: float,
    observer_tau_s: float,
) -> Sequence[VehicleLimits]:
    """``VehicleArrayModel``'s arguments checked; its limits, one per vehicle."""
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] == 0:
        raise ValueError(f"positions_ned: expected an (N, 3) array, N ≥ 1, got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions_ned: must be finite")
    n = pos.shape[0]
    if isinstance(limits, VehicleLimits):
        limits = [limits] * n
    if len(limits) != n:
        raise ValueError(f"limits: expected {n} VehicleLimits, got {len(limits)}")
    for name, value in (
        ("gust_std_mps", gust_std_mps),
        ("drag_per_s", drag_per_s),
    ):
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"{name}: must be finite and >= 0, got {value}")
    for name, value in (
        ("gust_tau_s", gust_tau_s),
        ("observer_tau_s", observer_tau_s),
    ):
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name}: must be finite and > 0, got {value}")
    return limits


class VehicleArrayModel:
    """N multicopters under a position controller, stepped together.

    Horizontal control, per vehicle, along the line to its setpoint (distance ``d``,
    closing speed ``s``, acceleration along the line ``a_s``):

    - ``braking_speed(d)`` is the fastest a vehicle braking at full deceleration
      may be at ``d`` and still release the deceleration at the jerk limit exactly
      as it stops; the last millimetres are a linear ``k_p·d`` law so holding does
      not chatter.
    - While the vehicle could still stop in time from ``(s, a_s)``
      (``stopping_distance_from`` ≤ ``d``) it flies at the speed limit. Once it can
      no longer, it ramps the deceleration up and then follows the braking curve,
      with the curve's slope as acceleration feed-forward. Deciding on the current
      acceleration is what lets a vehicle chasing a carrot just beyond its braking
      distance keep its speed while a fixed setpoint is still met without overshoot.
    - Velocity errors give ``unit(e_v)·min(sqrt(2·j·|e_v|), k_v·|e_v|)``: the
      acceleration runs out at the jerk limit just as the velocity arrives.
    - The command is limited to ``max_accel`` in magnitude and the real acceleration
      moves towards it by at most ``jerk·dt`` per step.
    - In the autopilot's own position hold (TAKEOFF, HOLD, LAND), a vehicle moving
      across the line to its hold point (speed ``v_t`` across it) sees that line turn
      at ``ω = v_t/d``, and a velocity reference ``v·u`` turning at ω
      needs the jerk ``v·ω²`` just to be followed. The reference speed is capped at
      ``ORBIT_JERK_SHARE·j/ω²``, so that the jerk-limited acceleration can follow it
      and still has jerk left to cancel ``v_t``. Without the cap a vehicle that came
      near its hold point with a little sideways speed could end up circling it for
      ever (≈ 1.5 m/s at ≈ 1.3 m, the acceleration lagging the turning command by
      the jerk limit and pumping speed into the circle); with it the circle decays
      and the vehicle stops on the point, as an autopilot's position hold does.
      Offboard setpoints (POSITION) are flown as before (``ORBIT_CAP_IN_POSITION``):
      with the cap there too, a UAV turning towards a carrot 2–4 m ahead slowed in
      sharp turns and the chapter-5 ca3 at 3 m/s, reaction 5 m had a run at 4.62 m.

    The braking maths plans with ``JERK_MARGIN``/``STOP_JERK_MARGIN`` of the jerk
    limit; the rest absorbs the lag of a discrete step. The result: trapezoid-like
    legs with S-shaped corners (mission time within a few % of ``d/v + v/a`` to the
    1 m goal tolerance), no overshoot at a fixed setpoint.

    Controllers act on the *estimated* position (truth plus the GPS error the world
    passes to ``step``), as a real autopilot flies on its EKF estimate: a vehicle
    with a 1 m GPS error really ends up 1 m away from its setpoint.

    Wind is a disturbance acceleration ``drag_per_s·(wind + gust)`` (the drag of the
    vehicle's own motion is assumed compensated by the autopilot); gusts are a
    first-order Gauss-Markov velocity per vehicle. The autopilot cancels the
    disturbance with an observer of time constant ``observer_tau_s``, so a constant
    wind causes only a transient offset.

    Vertical control is simpler: ``v_z = clip(k_z·error, climb, descent)`` tracked
    with an acceleration limit. Ground is at each vehicle's starting ``down``.

    Commands take a vehicle index and put it into a mode; they check their arguments
    (``CommandRejected``) but not whether PX4 would take them, and ``step(dt)`` moves
    the vehicles without ever changing a mode: those rules (offboard entry and loss,
    the end of a take-off or a landing, disarming) are ``swarm_agent.sim.px4_rules``.
    """

    K_P = 16.0
    """Position gain of the last millimetres of an approach, 1/s."""
    K_V = 4.0
    """Velocity gain for small velocity errors, 1/s."""
    JERK_MARGIN = 0.9
    """Fraction of the jerk limit the braking curve plans with."""
    STOP_JERK_MARGIN = 0.9
    """Fraction of the jerk limit the when-to-brake decision plans with."""
    K_Z = 1.0
    """Vertical position gain, 1/s."""
    K_VZ = 5.0
    """Vertical velocity gain, 1/s."""
    ORBIT_JERK_SHARE = 0.5
    """Share of the planning jerk a turning velocity reference may take (see above)."""
    ORBIT_CAP_IN_POSITION = False
    """Whether the cap also applies to offboard setpoints (POSITION), not only to the
    autopilot's own hold (see above); off."""

    def __init__(
        self,
        positions_ned: npt.ArrayLike,
        limits: VehicleLimits | Sequence[VehicleLimits] = VehicleLimits(),
        *,
        rng: np.random.Generator,
        wind_ne_mps: tuple[float, float] = (0.0, 0.0),
        gust_std_mps: float = 0.0,
        gust_tau_s: float = 2.0,
        drag_per_s: float = 0.3,
        observer_tau_s: float = 1.0,
    ) -> None:
        pos = np.array(positions_ned, dtype=np.float64)
        limits = _checked_limits(pos, limits, gust_std_mps, gust_tau_s, drag_per_s, observer_tau_s)
        self.n = pos.shape[0]
        self.rng = rng
        self._set_limits(limits)
        self.wind = np.array(wind_ne_mps, dtype=np.float64)
        self.gust_std = gust_std_mps
        self.gust_tau = gust_tau_s
        self.drag = drag_per_s
        self.observer_tau = observer_tau_s
        self._init_state(pos)

    def _set_limits(self, limits: Sequence[VehicleLimits]) -> None:
        """The limits per vehicle as arrays, with the braking terms and the rows' floats."""

        def col(name: str) -> FloatArray:
            return np.array([getattr(lim, name) for lim in limits], dtype=np.float64)

        self.a_max = col("max_accel_mps2")
        self.jerk = col("jerk_mps3")
        self.peak_speed = col("peak_speed_mps")
        self.climb = col("climb_mps")
        self.descent = col("descent_mps")
        self.a_z_max = col("vertical_accel_mps2")
        self.takeoff_speed = col("takeoff_speed_mps")
        self.land_speed = col("land_speed_mps")
        self.spool_up_s = col("spool_up_s")
        self.land_detect_s = col("land_detect_s")
        self.j_plan = self.jerk * self.JERK_MARGIN
        self.j_stop = self.jerk * self.STOP_JERK_MARGIN
        # Terms of the braking maths that depend only on the limits, computed once by
        # the very expressions the step used to evaluate (so the values are the same).
        v_r = self.a_max * self.a_max / (2.0 * self.j_plan)
        self._d_r = v_r * self.a_max / (3.0 * self.j_plan)
        self._v_r2 = v_r * v_r
        self._two_a = 2.0 * self.a_max
        self._inv_2j_stop = 0.5 / self.j_stop
        self._two_a2 = 2.0 * self.a_max * self.a_max

        # The same per vehicle as plain floats, for the row-by-row step: the horizontal
        # controller's limits with the precomputed braking terms, and the vertical's.
        def rows(names: str) -> list[tuple[float, ...]]:
            return list(zip(*(getattr(self, name).tolist() for name in names.split()), strict=True))

        self._row_horizontal = rows(
            "a_max jerk j_plan j_stop peak_speed _d_r _v_r2 _two_a _inv_2j_stop _two_a2"
        )
        self._row_vertical = rows("climb descent a_z_max takeoff_speed land_speed")

    def _init_state(self, pos: FloatArray) -> None:
        """The kinematic state at rest at ``pos``, on the ground, disarmed, and the commands."""
        n = self.n
        # The kinematic state: numpy arrays, or (``_rows``, n <= SCALAR_MAX_VEHICLES)
        # rows of plain floats with the arrays built only when read (``pos`` etc.).
        self._rows = False
        self._pos: FloatArray | None = pos
        self._vel: FloatArray | None = np.zeros((n, 3))
        self._acc: FloatArray | None = np.zeros((n, 3))
        self._p: list[tuple[float, float, float]] = []
        self._v: list[tuple[float, float, float]] = []
        self._a: list[tuple[float, float, float]] = []
        self.ground_d = pos[:, 2].copy()
        self.mode = np.full(n, _GROUND, dtype=np.int8)
        self.armed = np.zeros(n, dtype=np.bool_)
        self.cmd_setpoint = pos.copy()
        """Last offboard setpoint (flown in POSITION)."""
        self.cmd_speed = np.full(n, 1.0)
        self.hold_point = pos.copy()
        """Target of TAKEOFF, HOLD and LAND (horizontal, and vertical for the first two)."""
        self.mode_timer = np.zeros(n)
        """Spool-up time in TAKEOFF."""
        self.est_offset = np.zeros((n, 3))
        """Estimate minus truth, as of the last step (the GPS error)."""
        self.gust = np.zeros((n, 2))
        self.dist_est = np.zeros((n, 2))
        self.time_s = 0.0

    # -- commands (index i) --------------------------------------------------------
    def _check(self, i: int) -> None:
        if not 0 <= i < self.n:
            raise IndexError(f"vehicle index {i} out of range 0..{self.n - 1}")

    def arm(self, i: int) -> None:
        self._check(i)
        self.armed[i] = True

    def disarm(self, i: int) -> None:
        self._check(i)
        self.armed[i] = False

    def takeoff(self, i: int, altitude_m: float) -> None:
        """Spool up and climb to ``altitude_m`` above the origin (down = −altitude)."""
        self._check(i)
        if not math.isfinite(altitude_m) or altitude_m <= 0:
            raise CommandRejected(f"takeoff altitude must be > 0 m, got {altitude_m}")
        if -altitude_m >= self.ground_d[i]:
            raise CommandRejected(
                f"vehicle {i}: takeoff altitude {altitude_m} m is not above the ground "
                f"({-self.ground_d[i]:.2f} m)"
            )
        est = self.pos[i] + self.est_offset[i]
        self.hold_point[i] = (est[0], est[1], -altitude_m)
        if self.mode[i] == _GROUND:
            self.mode_timer[i] = 0.0
        else:
            self.mode_timer[i] = self.spool_up_s[i]
        self.mode[i] = _TAKEOFF

    def set_setpoint(self, i: int, position_ned: Sequence[float], speed_mps: float) -> None:
        """Store the offboard setpoint; flown only in POSITION mode."""
        self._check(i)
        p = np.asarray(position_ned, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise CommandRejected(f"setpoint must be 3 finite numbers (NED), got {position_ned!r}")
        if not math.isfinite(speed_mps) or speed_mps <= 0:
            raise CommandRejected(f"setpoint speed must be > 0 m/s, got {speed_mps}")
        self.cmd_setpoint[i] = p
        self.cmd_speed[i] = speed_mps

    def start_offboard(self, i: int) -> None:
        """Fly the offboard setpoint (POSITION)."""
        self._check(i)
        self.mode[i] = _POSITION

    def hold(self, i: int) -> None:
        """Brake to a stop and hold there (on the ground: stay there)."""
        self._check(i)
        if self.mode[i] == _GROUND:
            return
        mask = np.zeros(self.n, dtype=np.bool_)
        mask[i] = True
        self.enter_hold(mask)

    def land(self, i: int) -> None:
        self._check(i)
        if self.mode[i] in (_GROUND, _LAND):
            return
        est = self.pos[i] + self.est_offset[i]
        stop = self._stop_point(np.array([i]))[0]
        self.hold_point[i] = (stop[0], stop[1], est[2])
        self.mode[i] = _LAND

    def in_air(self) -> BoolArray:
        """Vehicles more than 5 cm above their ground."""
        if self._rows:
            ground = self.ground_d.tolist()
            return np.array([g - p[2] > IN_AIR_M for g, p in zip(ground, self._p, strict=True)])
        return np.asarray(self.ground_d - self.pos[:, 2] > IN_AIR_M)

    def in_air_at(self, i: int) -> bool:
        """``in_air()[i]``, without computing every row."""
        if self._rows:
            return bool(self.ground_d.item(i) - self._p[i][2] > IN_AIR_M)
        return bool(self.ground_d[i] - self.pos[i, 2] > IN_AIR_M)

    # -- state -------------------------------------------------------------------------
    # ``pos``, ``vel`` and ``acc`` are (N, 3) arrays. Up to SCALAR_MAX_VEHICLES the
    # model keeps them as rows of floats and builds the arrays only when read; those
    # are then read-only (the model, not its reader, changes the state).
    @property
    def pos(self) -> FloatArray:
        """True positions, NED, m (N, 3)."""
        arr = self._pos
        if arr is None:
            arr = self._pos = _frozen(self._p)
        return arr

    @property
    def vel(self) -> FloatArray:
        """True velocities, NED, m/s (N, 3)."""
        arr = self._vel
        if arr is None:
            arr = self._vel = _frozen(self._v)
        return arr

    @property
    def acc(self) -> FloatArray:
        """Accelerations commanded by the autopilots (the disturbance excluded), m/s² (N, 3)."""
        arr = self._acc
        if arr is None:
            arr = self._acc = _frozen(self._a)
        return arr

    def _set_rows(self, rows: bool) -> None:
        """Switch how the kinematic state is held (see ``pos``)."""
        if rows == self._rows:
            return
        if rows:
            self._p = [(r[0], r[1], r[2]) for r in self.pos.tolist()]
            self._v = [(r[0], r[1], r[2]) for r in self.vel.tolist()]
            self._a = [(r[0], r[1], r[2]) for r in self.acc.tolist()]
            self._pos = self._vel = self._acc = None
        else:
            self._pos = np.array(self.pos)
            self._vel = np.array(self.vel)
            self._acc = np.array(self.acc)
            self._p, self._v, self._a = [], [], []
        self._rows = rows

    # -- stepping --------------------------------------------------------------------
    def _stop_point(self, idx: npt.NDArray[np.intp]) -> FloatArray:
        """Estimated horizontal position where vehicles ``idx`` come to rest if braking now."""
        v = self.vel[idx, :2]
        speed = np.sqrt(np.einsum("ij,ij->i", v, v))
        direction = v / np.maximum(speed, 1e-9)[:, None]
        a_along = np.einsum("ij,ij->i", self.acc[idx, :2] + self.dist_est[idx], direction)
        d = stopping_distance_from(speed, a_along, self.a_max[idx], self.j_stop[idx])
        return np.asarray(self.pos[idx, :2] + self.est_offset[idx, :2] + direction * d[:, None])

    def enter_hold(self, mask: BoolArray) -> None:
        """Vehicles ``mask`` brake to a stop and hold there (HOLD)."""
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        self.hold_point[idx, :2] = self._stop_point(idx)
        # Keep the altitude target of a take-off; otherwise hold the current altitude.
        from_takeoff = self.mode[idx] == _TAKEOFF
        est_d = self.pos[idx, 2] + self.est_offset[idx, 2]
        self.hold_point[idx, 2] = np.where(from_takeoff, self.hold_point[idx, 2], est_d)
        self.mode[idx] = _HOLD

    def end_takeoff(self, mask: BoolArray) -> None:
        """Vehicles ``mask`` (in TAKEOFF) hold at the take-off altitude (HOLD)."""
        self.mode[mask] = _HOLD

    def touch_down(self, mask: BoolArray) -> None:
        """Vehicles ``mask`` (landing, on the ground) stop: motors idle (GROUND)."""
        idx = np.flatnonzero(mask)
        self.mode[idx] = _GROUND
        self.dist_est[idx] = 0.0
        if self._rows:
            zero = (0.0, 0.0, 0.0)
            for i in idx.tolist():
                self._v[i] = zero
                self._a[i] = zero
            self._vel = self._acc = None
        else:
            assert self._vel is not None and self._acc is not None
            self._vel[idx] = 0.0
            self._acc[idx] = 0.0
        self.hold_point[idx] = self.pos[idx]

    def step(self, dt: float, est_offset_ned: FloatArray | None = None) -> None:
        """Advance every vehicle by ``dt`` seconds.

        ``est_offset_ned`` (N, 3) is what each autopilot's position estimate is off
        by (GPS error); the controllers fly on ``pos + est_offset``.
        """
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if est_offset_ned is not None:
            self.est_offset = est_offset_ned
        self.time_s += dt
        rows = self.n <= SCALAR_MAX_VEHICLES
        if rows != self._rows:
            self._set_rows(rows)
        if rows:
            self._step_rows(dt)
        else:
            self._step_arrays(dt)

    def _step_arrays(self, dt: float) -> None:
        mode = self.mode
        counts = np.bincount(mode, minlength=5)
        position = mode == _POSITION
        takeoff = mode == _TAKEOFF
        if counts[_TAKEOFF]:
            self.mode_timer[takeoff] += dt
            airborne = (mode != _GROUND) & ~(takeoff & (self.mode_timer < self.spool_up_s))
            if not airborne.any():
                return
        elif counts[_GROUND] == self.n:
            return
        else:
            airborne = mode != _GROUND
        self._move_arrays(dt, position, takeoff, airborne, counts)
        self._ground_contact(airborne)

    def _disturbance(self, dt: float, airborne: BoolArray) -> FloatArray | None:
        """Advance gusts and the disturbance observer; the disturbance acceleration
        (N, 2), or None without wind and gusts."""
        if not (self.gust_std > 0 or self.wind.any()):
            return None
        if self.gust_std > 0:
            phi = math.exp(-dt / self.gust_tau)
            noise = self.rng.standard_normal((self.n, 2))
            self.gust = self.gust * phi + noise * (self.gust_std * math.sqrt(1.0 - phi * phi))
        dist_acc = np.where(airborne[:, None], self.drag * (self.wind + self.gust), 0.0)
        self.dist_est += (dist_acc - self.dist_est) * min(1.0, dt / self.observer_tau)
        return np.asarray(dist_acc)

    def _move_arrays(
        self,
        dt: float,
        position: BoolArray,
        takeoff: BoolArray,
        airborne: BoolArray,
        counts: npt.NDArray[np.intp],
    ) -> None:
        """The controllers and the integration, for all vehicles at once.

        Every row is computed (cheaper than gathering), rows on the ground are zeroed
        at the end; so where all flying vehicles are alike, a row-wise choice between
        two values can take the one they need. x and y go as (N, 2) arrays: the same
        arithmetic per element as two columns, in half the operations.
        """
        mode = self.mode
        pos, vel = self.pos, self.vel
        n_air = self.n - int(counts[_GROUND]) if not counts[_TAKEOFF] else -1
        est = pos + self.est_offset
        if counts[_POSITION] == n_air:
            target = self.cmd_setpoint
            speed_lim = np.minimum(self.cmd_speed, self.peak_speed)
        elif counts[_POSITION]:
            target = np.where(position[:, None], self.cmd_setpoint, self.hold_point)
            speed_lim = np.where(position, np.minimum(self.cmd_speed, self.peak_speed), 2.0)
        else:
            target = self.hold_point
            speed_lim = np.full(self.n, 2.0)
        new_acc = self._horizontal_arrays(dt, est, target, speed_lim, position)

        dist_acc = self._disturbance(dt, airborne)

        # -- vertical ---------------------------------------------------------------
        up_lim = (
            np.where(takeoff, self.takeoff_speed, self.climb) if counts[_TAKEOFF] else self.climb
        )
        vz_des = np.minimum(
            np.maximum(self.K_Z * (target[:, 2] - est[:, 2]), -up_lim), self.descent
        )
        if counts[_LAND]:
            vz_des = np.where(mode == _LAND, self.land_speed, vz_des)
        new_acc[:, 2] = np.minimum(
            np.maximum(self.K_VZ * (vz_des - vel[:, 2]), -self.a_z_max), self.a_z_max
        )

        # -- integrate --------------------------------------------------------------
        grounded = ~airborne
        some_grounded = n_air != self.n
        if some_grounded:
            new_acc[grounded] = 0.0
        new_vel = vel + new_acc * dt
        if dist_acc is not None:
            new_vel[:, :2] += dist_acc * dt
        if some_grounded:
            new_vel[grounded] = 0.0
        self._acc = new_acc
        self._vel = new_vel
        self._pos = pos + new_vel * dt

    def _horizontal_arrays(
        self,
        dt: float,
        est: FloatArray,
        target: FloatArray,
        speed_lim: FloatArray,
        position: BoolArray,
    ) -> FloatArray:
        """The horizontal controller of every vehicle: the new accelerations, down unset."""
        vel, acc = self.vel, self.acc
        dist_est = self.dist_est
        e = target[:, :2] - est[:, :2]
        dist = np.hypot(e[:, 0], e[:, 1])
        u = e * (1.0 / np.maximum(dist, 1e-9))[:, None]
        v2 = vel[:, :2]
        sv = v2 * u
        s_close = sv[:, 0] + sv[:, 1]
        # Speed across the line to the setpoint: the reference turns at v_t/d, and one
        # of speed v turning at ω needs jerk v·ω² (see the class docstring).
        v_t = v2[:, 0] * u[:, 1] - v2[:, 1] * u[:, 0]
        vt2 = v_t * v_t
        orbit = vt2 > 0.0
        if not self.ORBIT_CAP_IN_POSITION:
            orbit &= ~position
        if orbit.any():
            cap = self.ORBIT_JERK_SHARE * self.j_plan * dist * dist / np.maximum(vt2, 1e-200)
            speed_lim = np.where(orbit, np.minimum(speed_lim, cap), speed_lim)
        # The net acceleration: the part spent against the wind does not move it.
        sa = (acc[:, :2] + dist_est) * u
        a_close = sa[:, 0] + sa[:, 1]
        v_curve, slope = _braking_speed_pre(
            dist, self.a_max, self.j_plan, self._d_r, self._v_r2, self._two_a
        )
        kpd = self.K_P * dist
        linear = kpd < v_curve
        if linear.any():
            v_curve = np.where(linear, kpd, v_curve)
            slope = np.where(linear, self.K_P, slope)
        # Must it start braking now to stop at the setpoint, given where its
        # acceleration already is? Then ramp the deceleration up (the jerk limiter
        # does the ramp) until the vehicle meets the braking curve, and follow it.
        d_stop = _stopping_distance_from_pre(
            s_close, a_close, self.a_max, self.j_stop, self._inv_2j_stop, self._two_a2
        )
        ramping = (d_stop >= dist) & (s_close > 0.0) & (s_close < v_curve)
        on_curve = v_curve < speed_lim
        # d(v_des)/dt along the curve: the speed it asks for falls as the distance does.
        ff = np.where(on_curve, -slope * np.maximum(s_close, 0.0), 0.0)
        if ramping.any():
            v_des = np.where(ramping, s_close, np.minimum(v_curve, speed_lim))
            ff = np.where(ramping, -self.a_max, ff)
        else:
            v_des = np.minimum(v_curve, speed_lim)
        ev = u * v_des[:, None] - v2
        ev_n = np.hypot(ev[:, 0], ev[:, 1])
        # sqrt(2·j·|e|)/|e| without dividing by zero.
        gain = np.minimum(np.sqrt(2.0 * self.j_plan / np.maximum(ev_n, 1e-12)), self.K_V)
        c = u * ff[:, None] + ev * gain[:, None] - dist_est
        scale = np.minimum(1.0, self.a_max / np.maximum(np.hypot(c[:, 0], c[:, 1]), 1e-12))
        da = c * scale[:, None] - acc[:, :2]
        jdt = self.jerk * dt
        scale = np.minimum(1.0, jdt / np.maximum(np.hypot(da[:, 0], da[:, 1]), 1e-12))
        new_acc = np.empty_like(acc)
        np.add(acc[:, :2], da * scale[:, None], out=new_acc[:, :2])
        return new_acc

    def _step_rows(self, dt: float) -> None:
        """``_step_arrays`` vehicle by vehicle in plain floats: the same control laws,
        cheaper for a few vehicles than ~100 array operations. (Equal to rounding:
        ``math.hypot`` and ``math.cbrt`` may differ from numpy's in the last bit.)

        ``min``/``max`` are written out as conditional expressions that pick the same
        operand as the builtins (``max(x, c)`` is ``c if c > x else x``), and
        ``np.minimum(x, 0.0)`` as ``x if not x >= 0.0 else 0.0``.
        """
        modes = self.mode.tolist()
        flying = self._flying_rows(dt, modes)
        if flying is None:
            return
        off = self.est_offset.tolist()
        setpoints = self.cmd_setpoint.tolist() if _POSITION in modes else None
        holds = self.hold_point.tolist()
        new_acc = self._horizontal_rows(dt, modes, flying, off, setpoints, holds)
        gusts = None
        if self.gust_std > 0 or self.wind.any():
            dist_acc = self._disturbance(dt, np.array(flying))
            if dist_acc is not None:
                gusts = dist_acc.tolist()
        self._vertical_rows(dt, modes, flying, off, setpoints, holds, new_acc, gusts)

    def _flying_rows(self, dt: float, modes: list[int]) -> list[bool] | None:
        """Advance the spool-up timers; which vehicles fly this step (None: none does)."""
        n = self.n
        if _TAKEOFF in modes:
            timers = self.mode_timer
            flying = []
            for i in range(n):
                m = modes[i]
                if m == _TAKEOFF:
                    t = timers.item(i) + dt
                    timers[i] = t
                    flying.append(not t < self.spool_up_s.item(i))
                else:
                    flying.append(m != _GROUND)
            if True not in flying:
                return None
        elif modes.count(_GROUND) == n:
            return None
        else:
            flying = [m != _GROUND for m in modes]
        return flying

    def _horizontal_rows(
        self,
        dt: float,
        modes: list[int],
        flying: list[bool],
        off: list[list[float]],
        setpoints: list[list[float]] | None,
        holds: list[list[float]],
    ) -> list[tuple[float, float, float]]:
        """The horizontal controller per vehicle: the new accelerations, down still 0.0."""
        pos, vel, acc = self._p, self._v, self._a
        dist_est = self.dist_est.tolist()
        speeds = self.cmd_speed.tolist()
        consts = self._row_horizontal
        k_p, k_v = self.K_P, self.K_V
        orbit_share = self.ORBIT_JERK_SHARE
        cap_in_position = self.ORBIT_CAP_IN_POSITION
        zero = (0.0, 0.0, 0.0)
        new_acc: list[tuple[float, float, float]] = []
        for i in range(self.n):
            if not flying[i]:
                new_acc.append(zero)
                continue
            a_max, jerk, j_plan, j_stop, peak, d_r, v_r2, two_a, inv_2j, two_a2 = consts[i]
            m = modes[i]
            p0, p1, _ = pos[i]
            v0, v1, _ = vel[i]
            a0, a1, _ = acc[i]
            o = off[i]
            de0, de1 = dist_est[i]
            if m == _POSITION and setpoints is not None:
                t0, t1, _ = setpoints[i]
                speed_lim = speeds[i]
                if peak < speed_lim:
                    speed_lim = peak
            else:
                t0, t1, _ = holds[i]
                speed_lim = 2.0
            ex = t0 - (p0 + o[0])
            ey = t1 - (p1 + o[1])
            dist = math.hypot(ex, ey)
            inv = 1.0 / (1e-9 if 1e-9 > dist else dist)
            ux = ex * inv
            uy = ey * inv
            s_close = v0 * ux + v1 * uy
            # The cap of a turning reference (see _horizontal_arrays).
            v_t = v0 * uy - v1 * ux
            vt2 = v_t * v_t
            if vt2 > 0.0 and (cap_in_position or m != _POSITION):
                cap = orbit_share * j_plan * dist * dist / (1e-200 if 1e-200 > vt2 else vt2)
                if cap < speed_lim:
                    speed_lim = cap
            # braking_speed(dist, a_max, j_plan)
            d = 1e-12 if 1e-12 > dist else dist
            if d <= d_r:
                tau = math.cbrt(6.0 * d / j_plan)
                v_curve = 0.5 * j_plan * tau * tau
                slope = 2.0 / tau
            else:
                v_curve = math.sqrt(v_r2 + two_a * (d - d_r))
                slope = a_max / (1e-12 if 1e-12 > v_curve else v_curve)
            if k_p * dist < v_curve:
                v_curve, slope = k_p * dist, k_p
            if 0.0 < s_close < v_curve and _late_to_brake(
                s_close, -((a0 + de0) * ux + (a1 + de1) * uy), dist, a_max, j_stop, inv_2j, two_a2
            ):
                v_des, ff = s_close, -a_max
            elif v_curve < speed_lim:
                v_des = v_curve
                ff = -slope * (0.0 if 0.0 > s_close else s_close)
            else:
                v_des = speed_lim
                ff = 0.0
            evx = ux * v_des - v0
            evy = uy * v_des - v1
            ev = math.hypot(evx, evy)
            gain = math.sqrt(2.0 * j_plan / (1e-12 if 1e-12 > ev else ev))
            if k_v < gain:
                gain = k_v
            cx = ux * ff + evx * gain - de0
            cy = uy * ff + evy * gain - de1
            h = math.hypot(cx, cy)
            scale = a_max / (1e-12 if 1e-12 > h else h)
            if 1.0 < scale:
                scale = 1.0
            dax = cx * scale - a0
            day = cy * scale - a1
            h = math.hypot(dax, day)
            scale = jerk * dt / (1e-12 if 1e-12 > h else h)
            if 1.0 < scale:
                scale = 1.0
            new_acc.append((a0 + dax * scale, a1 + day * scale, 0.0))
        return new_acc

    def _vertical_rows(
        self,
        dt: float,
        modes: list[int],
        flying: list[bool],
        off: list[list[float]],
        setpoints: list[list[float]] | None,
        holds: list[list[float]],
        new_acc: list[tuple[float, float, float]],
        gusts: list[list[float]] | None,
    ) -> None:
        """The vertical controller per vehicle, then the integration of the new state rows."""
        pos, vel = self._p, self._v
        ground = self.ground_d.tolist()
        consts = self._row_vertical
        k_z, k_vz = self.K_Z, self.K_VZ
        zero = (0.0, 0.0, 0.0)
        new_vel: list[tuple[float, float, float]] = []
        new_pos: list[tuple[float, float, float]] = []
        for i in range(self.n):
            p0, p1, p2 = pos[i]
            if not flying[i]:
                new_vel.append(zero)
                new_pos.append((p0 + 0.0, p1 + 0.0, p2 + 0.0))
                continue
            v0, v1, v2 = vel[i]
            climb, descent, a_z_max, tko_speed, land_speed = consts[i]
            m = modes[i]
            if m == _LAND:
                vz_des = land_speed
            else:
                t = setpoints[i] if m == _POSITION and setpoints is not None else holds[i]
                up_lim = -tko_speed if m == _TAKEOFF else -climb
                vz_des = k_z * (t[2] - (p2 + off[i][2]))
                if up_lim > vz_des:
                    vz_des = up_lim
                if descent < vz_des:
                    vz_des = descent
            a2 = k_vz * (vz_des - v2)
            if -a_z_max > a2:
                a2 = -a_z_max
            if a_z_max < a2:
                a2 = a_z_max
            a0, a1, _ = new_acc[i]
            v0 = v0 + a0 * dt
            v1 = v1 + a1 * dt
            v2 = v2 + a2 * dt
            if gusts is not None:
                g = gusts[i]
                v0 += g[0] * dt
                v1 += g[1] * dt
            p2 = p2 + v2 * dt
            g_d = ground[i]
            # Ground contact: nothing sinks below its ground.
            if p2 >= g_d:
                p2 = g_d
                v2 = v2 if not v2 >= 0.0 else 0.0
                a2 = a2 if not a2 >= 0.0 else 0.0
            new_acc[i] = (a0, a1, a2)
            new_vel.append((v0, v1, v2))
            new_pos.append((p0 + v0 * dt, p1 + v1 * dt, p2))
        self._p, self._v, self._a = new_pos, new_vel, new_acc
        self._pos = self._vel = self._acc = None

    def _ground_contact(self, airborne: BoolArray) -> None:
        """Nothing sinks below its ground (rows on the ground are there already)."""
        new_pos, new_vel, new_acc = self.pos, self.vel, self.acc
        below = (new_pos[:, 2] >= self.ground_d) & airborne
        if below.any():
            new_pos[below, 2] = self.ground_d[below]
            new_vel[below, 2] = np.minimum(new_vel[below, 2], 0.0)
            new_acc[below, 2] = np.minimum(new_acc[below, 2], 0.0)


def _frozen(rows: list[tuple[float, float, float]]) -> FloatArray:
    arr = np.array(rows, dtype=np.float64)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True)
class GpsParams:
    """Receiver behaviour of SPEC §8 (measured on the dissertation's UAVs)."""

    interval_mean_s: float = 0.28859
    interval_std_s: float = 0.03575
    interval_min_s: float = 0.2
    interval_max_s: float = 0.5
    error_tau_s: float = 45.0
    """Correlation time of the position error (first-order Gauss-Markov)."""
    velocity_sigma_mps: float = 0.21
    """1σ per axis of the velocity error (2σ ±0.42 m/s), white."""
    vertical_ratio: float = 0.5
    """Vertical error 1σ as a fraction of the horizontal accuracy."""
    ekf_tau_s: float = 3.0
    """Lag with which the autopilot's estimate follows the receiver's error."""
    common_share: float = 0.0
    """Share of the position error's variance that all receivers have in common (the
    same satellites, ionosphere and troposphere seen side by side), in [0, 1]. 0: every
    receiver's error is independent (the default, the conservative case for relative
    positions); 1: all move together and relative positions are exact."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.common_share) and 0.0 <= self.common_share <= 1.0):
            raise ValueError(f"common_share: must be in [0, 1], got {self.common_share!r}")


class GpsArrayModel:
    """What the N GPS receivers report, given the true states.

    Each receiver produces fixes at its own irregular interval, drawn from
    N(mean, std) clipped to [min, max], with an independent phase. The horizontal
    position error is a first-order Gauss-Markov process per axis (correlation time
    ``error_tau_s``) whose stationary 1σ per axis is ``hacc/√2``, so the horizontal
    RMS error (DRMS) equals the reported ``hacc`` (``gps_hacc_m``; DRMS 1.1 m gives
    the 2.2 m "2σ" of SPEC §8). Velocity errors are white, 1σ 0.21 m/s per axis.

    ``err`` is the receiver's current position error; ``offset`` is the error of the
    autopilot's own estimate, the one it flies on: ``err`` low-passed with ``ekf_tau_s``
    (an EKF fusing GPS with the IMU moves smoothly, not in steps at every fix). A fix
    reports that estimate, ``truth + offset`` (as PX4 reports its EKF's position, the
    one its position controller uses): telemetry and controller agree, and a waypoint
    placed from telemetry lands where the planner meant it in the controller's frame.
    (Reporting the raw ``truth + err`` instead put the two frames 0.1–0.5 m apart and
    a lone UAV at 1 m/s, whose flight step is 0.75 m, took 12–24 % longer than d/v + v/a
    on the 20–40 m legs; now −5…−1 %, the 1 m GPS error shortening or lengthening the
    true path.) Between
    fixes a receiver reports its last fix dead-reckoned with the fix's velocity:
    ``fix + velocity × age`` (``reported``).

    Mode ``"ideal"``: no error, and every ``step`` is a fix.
    """

    def __init__(
        self,
        n: int,
        *,
        rng: np.random.Generator,
        hacc_m: float | Sequence[float] = 1.0,
        mode: str = "measured",
        params: GpsParams = GpsParams(),
    ) -> None:
        if mode not in ("ideal", "measured"):
            raise ValueError(f"gps: expected 'ideal' or 'measured', got {mode!r}")
        if n <= 0:
            raise ValueError(f"n: must be >= 1, got {n}")
        hacc = np.broadcast_to(np.asarray(hacc_m, dtype=np.float64), (n,)).copy()
        if not np.all(np.isfinite(hacc)) or np.any(hacc < 0):
            raise ValueError(f"hacc_m: must be finite and >= 0, got {hacc_m!r}")
        self.n = n
        self.rng = rng
        self.mode = mode
        self.params = params
        self.ideal = mode == "ideal"
        self.hacc = np.zeros(n) if self.ideal else hacc
        self.sigma_axis = self.hacc / math.sqrt(2.0)
        self.sigma_vert = self.hacc * params.vertical_ratio
        self.time_s = 0.0
        self.has_fix = np.zeros(n, dtype=np.bool_)
        self.fix_time = np.zeros(n)
        self.fix_pos = np.zeros((n, 3))
        self.fix_vel = np.zeros((n, 3))
        self.fix_count = np.zeros(n, dtype=np.int64)
        # 1σ of the position error per receiver and axis (N, E, D).
        self._sigma = np.stack([self.sigma_axis, self.sigma_axis, self.sigma_vert], axis=1)
        # Start the error in its stationary distribution, so statistics hold from t = 0.
        self.err = rng.standard_normal((n, 3)) * self._sigma
        # The common part (common_share > 0): one unit-σ Gauss-Markov process per axis
        # for all receivers; each receiver's error is √(1−c)·own + √c·σ_i·common.
        self._c = params.common_share
        self._own = self.err.copy()
        self._common = rng.standard_normal(3) if self._c > 0.0 else np.zeros(3)
        if self._c > 0.0:
            self.err = self._mix(np.arange(n))
        self.err_time = np.zeros(n)
        self.offset = self.err.copy()
        # Independent phases: the first fix of each receiver comes somewhere in one interval.
        self.next_fix = rng.uniform(0.0, 1.0, n) * self._intervals(n)

    def _mix(self, idx: npt.NDArray[np.intp]) -> FloatArray:
        c = self._c
        mixed: FloatArray = math.sqrt(1.0 - c) * self._own[idx] + math.sqrt(c) * (
            self._sigma[idx] * self._common
        )
        return mixed

    def _intervals(self, k: int) -> FloatArray:
        p = self.params
        draw = self.rng.normal(p.interval_mean_s, p.interval_std_s, k)
        return np.minimum(np.maximum(draw, p.interval_min_s), p.interval_max_s)

    def step(self, dt: float, true_pos: FloatArray, true_vel: FloatArray) -> BoolArray:
        """Advance by ``dt`` to the new true states; returns which receivers got a fix."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.time_s += dt
        t = self.time_s
        if self.ideal:
            self.fix_pos = np.array(true_pos, dtype=np.float64)
            self.fix_vel = np.array(true_vel, dtype=np.float64)
            self.fix_time[:] = t
            self.has_fix[:] = True
            self.fix_count += 1
            return np.ones(self.n, dtype=np.bool_)
        self.offset += (self.err - self.offset) * min(1.0, dt / self.params.ekf_tau_s)
        if self._c > 0.0:
            phi_c = math.exp(-dt / self.params.error_tau_s)
            self._common = self._common * phi_c + self.rng.standard_normal(3) * math.sqrt(
                1.0 - phi_c * phi_c
            )
        due = self.next_fix <= t
        idx = due.nonzero()[0]
        if idx.size:
            k = idx.size
            age = t - self.err_time[idx]
            phi = np.exp(-age / self.params.error_tau_s)[:, None]
            sig = self._sigma[idx]
            if self._c > 0.0:
                self._own[idx] = self._own[idx] * phi + self.rng.standard_normal(
                    (k, 3)
                ) * sig * np.sqrt(1.0 - phi * phi)
                self.err[idx] = self._mix(idx)
            else:
                self.err[idx] = self.err[idx] * phi + self.rng.standard_normal(
                    (k, 3)
                ) * sig * np.sqrt(1.0 - phi * phi)
            self.err_time[idx] = t
            vel_err = self.rng.standard_normal((k, 3)) * self.params.velocity_sigma_mps
            vel_err[:, 2] *= 0.5
            self.fix_pos[idx] = true_pos[idx] + self.offset[idx]
            self.fix_vel[idx] = true_vel[idx] + vel_err
            self.fix_time[idx] = t
            self.has_fix[idx] = True
            self.fix_count[idx] += 1
            # Next fix one interval after this one (not after `t`), so the physics
            # step does not stretch the intervals.
            nxt = self.next_fix[idx] + self._intervals(k)
            self.next_fix[idx] = np.maximum(nxt, t + 1e-9)
        return due

    def reported(self, i: int, t: float) -> tuple[FloatArray, FloatArray]:
        """Position and velocity receiver ``i`` reports at model time ``t``."""
        age = max(0.0, t - float(self.fix_time[i]))
        return self.fix_pos[i] + self.fix_vel[i] * age, self.fix_vel[i].copy()

    def reported_all(self, t: float) -> FloatArray:
        """Reported positions of all receivers at model time ``t``, (N, 3)."""
        age = np.maximum(0.0, t - self.fix_time)
        return np.asarray(self.fix_pos + self.fix_vel * age[:, None])


class RadioLossModel:
    """Per-frame delivery of a broadcast radio as a function of distance (SPEC §8).

    ``loss`` is ``"none"`` (every frame arrives), a probability in [0, 1] (fixed loss
    at any distance), or ``"xbee"``: the XBee 3 802.15.4 curve measured in the
    dissertation — no loss up to ``near_m`` (10 m), rising linearly to the plateau
    ``plateau`` (10 %) at ``far_m`` (15 m), flat until ``knee_m`` (60 % of the range),
    then rising quadratically to certain loss at ``range_m`` (default 100 m) and
    beyond.

    ``latency_s`` is the mean delivery delay (a 100-byte frame at 250 kbit/s takes
    3.2 ms on air, plus framing and the serial link: ≈ 5 ms); each frame gets a
    delay uniform in ``latency ± jitter``.
    """

    def __init__(
        self,
        loss: str | float = "none",
        *,
        range_m: float = 100.0,
        near_m: float = 10.0,
        far_m: float = 15.0,
        plateau: float = 0.10,
        latency_s: float = 0.005,
        jitter_s: float = 0.001,
    ) -> None:
        if isinstance(loss, str):
            if loss not in ("none", "xbee"):
                raise ValueError(
                    f"packet_loss: expected 'none', 'xbee' or a probability 0..1, got {loss!r}"
                )
            self.kind = loss
            self.p_fixed = 0.0
        elif isinstance(loss, int | float) and not isinstance(loss, bool):
            if not (math.isfinite(loss) and 0.0 <= loss <= 1.0):
                raise ValueError(f"packet_loss: a probability must be within 0..1, got {loss!r}")
            self.kind = "fixed"
            self.p_fixed = float(loss)
        else:
            raise ValueError(
                f"packet_loss: expected 'none', 'xbee' or a probability 0..1, got {loss!r}"
            )
        if not (0 < near_m < far_m < range_m) or not math.isfinite(range_m):
            raise ValueError(
                f"radio distances must satisfy 0 < near_m < far_m < range_m, got "
                f"{near_m}, {far_m}, {range_m}"
            )
        if not 0.0 <= plateau <= 1.0:
            raise ValueError(f"plateau: must be within 0..1, got {plateau}")
        if not (latency_s >= 0 and 0 <= jitter_s <= latency_s):
            raise ValueError(
                "latency_s and jitter_s: need 0 <= jitter_s <= latency_s, "
                f"got {latency_s}, {jitter_s}"
            )
        self.range_m = range_m
        self.near_m = near_m
        self.far_m = far_m
        self.knee_m = max(far_m, 0.6 * range_m)
        self.plateau = plateau
        self.latency_s = latency_s
        self.jitter_s = jitter_s

    def loss_probability(self, distance_m: npt.ArrayLike) -> FloatArray:
        """Probability that a frame sent over ``distance_m`` is lost."""
        d = np.asarray(distance_m, dtype=np.float64)
        if self.kind == "none":
            return np.zeros_like(d)
        if self.kind == "fixed":
            return np.full_like(d, self.p_fixed)
        ramp = self.plateau * (d - self.near_m) / (self.far_m - self.near_m)
        tail = (
            self.plateau
            + (1.0 - self.plateau) * ((d - self.knee_m) / (self.range_m - self.knee_m)) ** 2
        )
        p = np.where(d <= self.near_m, 0.0, np.where(d <= self.far_m, ramp, self.plateau))
        p = np.where(d > self.knee_m, tail, p)
        return np.asarray(np.where(d >= self.range_m, 1.0, p))

    def delivered(
        self, sender_pos: FloatArray, receiver_pos: FloatArray, rng: np.random.Generator
    ) -> BoolArray:
        """Which of the (N, 3) receivers get one frame from ``sender_pos`` (3,)."""
        if self.kind == "none":
            return np.ones(receiver_pos.shape[0], dtype=np.bool_)
        diff = receiver_pos - sender_pos
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        draw = rng.random(receiver_pos.shape[0])
        return np.asarray(draw >= self.loss_probability(dist))

    def latency(self, rng: np.random.Generator) -> float:
        """Delivery delay of one frame, seconds."""
        if self.jitter_s == 0:
            return self.latency_s
        return float(self.latency_s + rng.uniform(-self.jitter_s, self.jitter_s))
