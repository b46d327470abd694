"""PX4's behaviour rules over the vehicle model, for the in-process world and for
``autopilot-sim`` alike. Pure: no clock, ``now`` is passed in.

More in docs/modules.md."""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping, Sequence
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from swarm_agent.sim.models import BoolArray, CommandRejected, FloatArray, Mode, VehicleArrayModel

#: PX4 parameters these rules obey, with PX4's defaults (PX4-Autopilot main:
#: commander_params.yaml, battery_params_common.c).
DEFAULT_PARAMS: dict[str, float] = {
    "COM_OF_LOSS_T": 1.0,
    "COM_DISARM_LAND": 2.0,
    "COM_DISARM_PRFLT": 10.0,
    "COM_LOW_BAT_ACT": 0.0,
    "COM_FAIL_ACT_T": 5.0,
    "BAT_LOW_THR": 0.15,
    "BAT_CRIT_THR": 0.07,
    "BAT_EMERGEN_THR": 0.05,
}
LOW_BAT_WARN = 0
"""COM_LOW_BAT_ACT: warn only (PX4's default)."""
LOW_BAT_LAND = 2
"""COM_LOW_BAT_ACT: land at the critical level."""

#: OFFBOARD is taken after a setpoint stream of this long at more than this rate.
OFFBOARD_STREAM_S = 1.0
OFFBOARD_MIN_RATE_HZ = 2.0
#: A take-off ends (HOLD) within this of its altitude, slower than this.
TAKEOFF_REACHED_M = 0.2
TAKEOFF_REACHED_MPS = 0.2
#: Battery drain, percent per second, in the air (≈ 20 min endurance) and armed on the ground.
BATTERY_DRAIN_AIR_PCT_S = 100.0 / 1200.0
BATTERY_DRAIN_IDLE_PCT_S = 0.01
#: The mode PX4 boots in (COM_FLTMODE_BOOT's default, 4: Hold).
BOOT_MODE = "HOLD"

_GROUND, _TAKEOFF, _POSITION, _HOLD, _LAND = (int(m) for m in Mode)
#: Model modes whose PX4 name is the mode itself; the others show the mode last chosen.
_SHOWN: dict[int, str] = {_TAKEOFF: "TAKEOFF", _POSITION: "OFFBOARD", _LAND: "LAND"}


class BatteryWarning(IntEnum):
    """PX4's battery warning levels (battery_status.warning)."""

    NONE = 0
    LOW = 1
    CRITICAL = 2
    EMERGENCY = 3


class TemporarilyRejected(CommandRejected):
    """Refused now, may be taken later (MAV_RESULT_TEMPORARILY_REJECTED)."""


def check_params(params: Mapping[str, float]) -> dict[str, float]:
    """DEFAULT_PARAMS updated with ``params``; ValueError naming an unknown or bad one."""
    merged = dict(DEFAULT_PARAMS)
    for name, value in params.items():
        if name not in DEFAULT_PARAMS:
            raise ValueError(
                f"unknown parameter {name!r} (known: {', '.join(sorted(DEFAULT_PARAMS))})"
            )
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"parameter {name}: must be a finite number, got {value}")
        merged[name] = value
    if not merged["COM_OF_LOSS_T"] > 0:
        raise ValueError(f"parameter COM_OF_LOSS_T: must be > 0, got {merged['COM_OF_LOSS_T']}")
    if not merged["COM_FAIL_ACT_T"] >= 0:
        raise ValueError(f"parameter COM_FAIL_ACT_T: must be >= 0, got {merged['COM_FAIL_ACT_T']}")
    if merged["COM_LOW_BAT_ACT"] not in (LOW_BAT_WARN, LOW_BAT_LAND):
        raise ValueError(
            f"parameter COM_LOW_BAT_ACT: 0 (warning) or 2 (land) are simulated, "
            f"got {merged['COM_LOW_BAT_ACT']:g}"
        )
    low, crit, emergency = (merged[k] for k in ("BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR"))
    if not 0 < emergency < crit < low < 1:
        raise ValueError(
            "parameters BAT_EMERGEN_THR < BAT_CRIT_THR < BAT_LOW_THR must lie within 0..1, "
            f"got {emergency:g}, {crit:g}, {low:g}"
        )
    return merged


def offboard_lost(setpoint_age_s: FloatArray, timeout_s: float) -> BoolArray:
    """No setpoint for longer than COM_OF_LOSS_T: the offboard-loss failsafe."""
    return np.asarray(setpoint_age_s > timeout_s)


def takeoff_reached(altitude_error_m: FloatArray, speed_mps: FloatArray) -> BoolArray:
    """A take-off is over: at its altitude and (nearly) still."""
    return np.asarray(
        (np.abs(altitude_error_m) < TAKEOFF_REACHED_M) & (speed_mps < TAKEOFF_REACHED_MPS)
    )


def battery_drain_pct_s(in_air: BoolArray, armed: BoolArray) -> FloatArray:
    """Percent per second: in the air, armed on the ground, or disarmed (none)."""
    return np.where(in_air, BATTERY_DRAIN_AIR_PCT_S, np.where(armed, BATTERY_DRAIN_IDLE_PCT_S, 0.0))


def battery_warning(remaining_pct: FloatArray, params: Mapping[str, float]) -> npt.NDArray[np.int8]:
    """PX4's warning level for each battery (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR)."""
    frac = np.asarray(remaining_pct, dtype=np.float64) / 100.0
    level = np.zeros(frac.shape, dtype=np.int8)
    level[frac < params["BAT_LOW_THR"]] = BatteryWarning.LOW
    level[frac < params["BAT_CRIT_THR"]] = BatteryWarning.CRITICAL
    level[frac < params["BAT_EMERGEN_THR"]] = BatteryWarning.EMERGENCY
    return level


def battery_lands(level: int, low_bat_act: float) -> bool:
    """Whether PX4 lands at this warning level (COM_LOW_BAT_ACT 2: critical and below)."""
    return low_bat_act == LOW_BAT_LAND and level >= BatteryWarning.CRITICAL


class SetpointStream:
    """When one vehicle's position setpoints arrived, to tell a stream from a trickle."""

    __slots__ = ("start_s", "times")

    def __init__(self) -> None:
        self.times: collections.deque[float] = collections.deque(maxlen=256)
        self.start_s: float | None = None
        """First setpoint after the last gap longer than COM_OF_LOSS_T."""

    def add(self, now: float, loss_timeout_s: float) -> None:
        if not self.times or now - self.times[-1] > loss_timeout_s:
            self.start_s = now
        self.times.append(now)

    def ok(self, now: float, loss_timeout_s: float) -> bool:
        """Setpoints for the last OFFBOARD_STREAM_S at more than OFFBOARD_MIN_RATE_HZ,
        the last one within ``loss_timeout_s``."""
        times = self.times
        if not times or self.start_s is None:
            return False
        if now - times[-1] > loss_timeout_s or now - self.start_s < OFFBOARD_STREAM_S:
            return False
        recent = sum(1 for t in times if now - t <= OFFBOARD_STREAM_S)
        return recent > OFFBOARD_MIN_RATE_HZ * OFFBOARD_STREAM_S


class Px4Rules:
    """PX4's commander over the N vehicles of ``model``: commands (vehicle index ``i``,
    time ``now``) are taken or raise ``CommandRejected``; ``step(now, dt)`` advances the
    physics and applies what PX4 does by itself. Returns events as ``(i, name)``."""

    def __init__(
        self,
        model: VehicleArrayModel,
        params: Mapping[str, float] | None = None,
        *,
        battery_pct: float | Sequence[float] = 100.0,
    ) -> None:
        n = model.n
        self.model = model
        self.params = check_params(params or {})
        self.battery_pct: FloatArray = np.broadcast_to(
            np.asarray(battery_pct, dtype=np.float64), (n,)
        ).copy()
        """Battery remaining, percent (change it with ``set_battery``)."""
        if not np.all((self.battery_pct >= 0.0) & (self.battery_pct <= 100.0)):
            raise ValueError("battery_pct: must be within 0..100")
        self.setpoint_age = np.full(n, np.inf)
        """Seconds since the last offboard setpoint."""
        self.selected = [BOOT_MODE] * n
        """The name shown in hold-like and ground phases: the mode last chosen or reached."""
        self.ground_s = np.zeros(n)
        """Time on the ground in LAND (the land detector)."""
        self.armed_s = np.full(n, np.nan)
        self.landed_s = np.full(n, np.nan)
        self.took_off = np.zeros(n, dtype=np.bool_)
        self.warning = battery_warning(self.battery_pct, self.params)
        self.warning_at_arming = self.warning.copy()
        self._next_warning_pct = self._warning_thresholds()
        self._warning_check_s = -math.inf
        """No battery reaches its next warning level before then (at the fastest drain)."""
        self._streams: dict[int, SetpointStream] = {}
        self._disarm_watch: set[int] = set()
        """Armed on the ground since arming or landing: may auto-disarm."""
        self._failsafe_land_s: dict[int, float] = {}
        """Battery failsafe: when vehicle i lands (after COM_FAIL_ACT_T in HOLD)."""

    # -- parameters and state --------------------------------------------------------
    def set_param(self, name: str, value: float) -> None:
        self.params = check_params({**self.params, name: value})
        self._next_warning_pct = self._warning_thresholds()
        self._warning_check_s = -math.inf

    def set_battery(self, i: int, pct: float) -> None:
        """Battery ``i`` now holds ``pct`` percent (a fault, a swap)."""
        if not 0.0 <= pct <= 100.0:
            raise ValueError(f"battery: must be within 0..100 %, got {pct}")
        self.battery_pct[i] = pct
        self._warning_check_s = -math.inf

    def _warning_thresholds(self) -> FloatArray:
        """Battery percent below which each vehicle reaches its next warning level."""
        p = self.params
        levels = [p["BAT_LOW_THR"], p["BAT_CRIT_THR"], p["BAT_EMERGEN_THR"], -math.inf]
        return np.array([100.0 * levels[w] for w in self.warning.tolist()])

    def flight_mode(self, i: int) -> str:
        """The PX4 mode name of vehicle ``i``."""
        return _SHOWN.get(int(self.model.mode[i])) or self.selected[i]

    def flight_modes(self) -> tuple[str, ...]:
        selected = self.selected
        return tuple(_SHOWN.get(m) or selected[k] for k, m in enumerate(self.model.mode.tolist()))

    def landed_state(self, i: int) -> str:
        """MAV_LANDED_STATE name: ON_GROUND, TAKING_OFF, IN_AIR or LANDING."""
        mode = int(self.model.mode[i])
        if mode == _GROUND:
            return "ON_GROUND"
        if mode == _TAKEOFF:
            return "TAKING_OFF"
        if mode == _LAND:
            return "LANDING"
        return "IN_AIR" if self.model.in_air_at(i) else "ON_GROUND"

    def stream_ok(self, i: int, now: float) -> bool:
        """Whether vehicle ``i``'s setpoints are a stream OFFBOARD would be taken on."""
        stream = self._streams.get(i)
        return stream is not None and stream.ok(now, self.params["COM_OF_LOSS_T"])

    # -- commands ----------------------------------------------------------------------
    def arm(self, i: int, now: float) -> None:
        m = self.model
        if m.armed[i]:
            return
        m.arm(i)
        self.armed_s[i] = now
        self.landed_s[i] = np.nan  # armed again after a landing: the pre-flight rule
        self.took_off[i] = False
        self.warning_at_arming[i] = self.warning[i]
        if m.mode[i] == _GROUND:
            self._disarm_watch.add(i)

    def disarm(self, i: int, now: float) -> None:
        m = self.model
        if not m.armed[i]:
            return
        if m.mode[i] != _GROUND:
            raise CommandRejected(f"refusing to disarm in flight ({self.flight_mode(i)})")
        m.disarm(i)
        self._disarm_watch.discard(i)
        self._failsafe_land_s.pop(i, None)

    def takeoff(self, i: int, altitude_m: float, now: float) -> None:
        """Climb to ``altitude_m`` above the origin, then HOLD."""
        m = self.model
        if not m.armed[i]:
            raise CommandRejected("takeoff refused: not armed")
        m.takeoff(i, altitude_m)
        self.took_off[i] = True
        self.landed_s[i] = np.nan
        self._disarm_watch.discard(i)

    def setpoint(self, i: int, now: float, position_ned: Sequence[float], speed_mps: float) -> None:
        """An offboard position setpoint (flown in OFFBOARD only)."""
        self.model.set_setpoint(i, position_ned, speed_mps)
        self.setpoint_age[i] = 0.0
        stream = self._streams.get(i)
        if stream is None:
            stream = self._streams[i] = SetpointStream()
        stream.add(now, self.params["COM_OF_LOSS_T"])

    def start_offboard(self, i: int, now: float) -> None:
        if not self.model.armed[i]:
            raise TemporarilyRejected("offboard refused: not armed")
        if not self.stream_ok(i, now):
            raise TemporarilyRejected(
                "offboard refused: no position setpoint stream "
                f"(> {OFFBOARD_MIN_RATE_HZ:g} Hz for {OFFBOARD_STREAM_S:g} s)"
            )
        self.model.start_offboard(i)

    def hold(self, i: int, now: float, name: str = "HOLD") -> None:
        """Stop and hold (on the ground: stay); ``name`` is the mode shown (HOLD, or a
        pilot's POSCTL/ALTCTL/MANUAL, flown as a hold)."""
        self.model.hold(i)
        self.selected[i] = name

    def land(self, i: int, now: float) -> None:
        mode = int(self.model.mode[i])
        if mode == _GROUND:
            raise CommandRejected("land refused: on the ground")
        if mode != _LAND:
            self.model.land(i)
            self.ground_s[i] = 0.0

    # -- time --------------------------------------------------------------------------
    def step(
        self, now: float, dt: float, est_offset_ned: FloatArray | None = None
    ) -> list[tuple[int, str]]:
        """Advance by ``dt`` to ``now``: the offboard-loss failsafe, the physics (flying
        on ``pos + est_offset_ned``), take-off and landing completion, the battery and
        auto-disarm."""
        m = self.model
        mode = m.mode
        events: list[tuple[int, str]] = []
        self.setpoint_age += dt
        counts = np.bincount(mode, minlength=5)
        if counts[_POSITION]:
            # Offboard loss (COM_OF_LOSS_T): HOLD, PX4's "hold" action, which is what
            # the agent must survive (PX4's COM_OBL_RC_ACT default differs by version).
            lost = (mode == _POSITION) & offboard_lost(
                self.setpoint_age, self.params["COM_OF_LOSS_T"]
            )
            if lost.any():
                if est_offset_ned is not None:
                    m.est_offset = est_offset_ned  # the hold point is where it thinks it is
                m.enter_hold(lost)
                for i in np.flatnonzero(lost).tolist():
                    self.selected[i] = "HOLD"
                    events.append((i, "offboard_lost"))
        m.step(dt, est_offset_ned)
        if counts[_TAKEOFF]:
            self._takeoffs(events)
        if counts[_LAND]:
            self._landings(now, dt, events)
        self.battery_pct = np.maximum(
            self.battery_pct - battery_drain_pct_s(m.in_air(), m.armed) * dt, 0.0
        )
        if now >= self._warning_check_s:
            self._battery_warnings(now, events)
        if self._disarm_watch:
            self._auto_disarm(now, events)
        if self._failsafe_land_s:
            self._failsafe_landings(now, events)
        return events

    def _takeoffs(self, events: list[tuple[int, str]]) -> None:
        m = self.model
        # Still spooling up: not yet off the ground.
        climbing = (m.mode == _TAKEOFF) & ~(m.mode_timer < m.spool_up_s)
        if not climbing.any():
            return
        vel = m.vel
        error = m.pos[:, 2] + m.est_offset[:, 2] - m.hold_point[:, 2]
        reached = climbing & takeoff_reached(error, np.sqrt(np.einsum("ij,ij->i", vel, vel)))
        if reached.any():
            m.end_takeoff(reached)
            for i in np.flatnonzero(reached).tolist():
                self.selected[i] = "HOLD"
                events.append((i, "takeoff_done"))

    def _landings(self, now: float, dt: float, events: list[tuple[int, str]]) -> None:
        m = self.model
        land = m.mode == _LAND
        touching = land & (m.pos[:, 2] >= m.ground_d)
        self.ground_s[land & ~touching] = 0.0
        self.ground_s[touching] += dt
        landed = touching & (self.ground_s >= m.land_detect_s)
        if landed.any():
            m.touch_down(landed)
            for i in np.flatnonzero(landed).tolist():
                self.selected[i] = "LAND"
                self.landed_s[i] = now
                if m.armed[i]:
                    self._disarm_watch.add(i)
                events.append((i, "landed"))

    def _battery_warnings(self, now: float, events: list[tuple[int, str]]) -> None:
        m = self.model
        margin = self.battery_pct - self._next_warning_pct
        if margin.min() > 0.0:
            self._warning_check_s = now + float(margin.min()) / BATTERY_DRAIN_AIR_PCT_S
            return
        level = battery_warning(self.battery_pct, self.params)
        worse = np.flatnonzero(level > self.warning).tolist()
        self.warning = np.maximum(self.warning, level)
        self._next_warning_pct = self._warning_thresholds()
        for i in worse:
            w = int(self.warning[i])
            events.append((i, f"battery_{BatteryWarning(w).name.lower()}"))
            # PX4 acts on a level worse than at arming only.
            if not (battery_lands(w, self.params["COM_LOW_BAT_ACT"]) and m.armed[i]):
                continue
            if w <= self.warning_at_arming[i] or i in self._failsafe_land_s:
                continue
            if int(m.mode[i]) in (_GROUND, _LAND):
                continue
            delay = self.params["COM_FAIL_ACT_T"]
            if delay > 0:
                self.hold(i, now)  # PX4 holds for COM_FAIL_ACT_T before the action
            self._failsafe_land_s[i] = now + delay
            events.append((i, "battery_failsafe"))

    def _failsafe_landings(self, now: float, events: list[tuple[int, str]]) -> None:
        for i, due in list(self._failsafe_land_s.items()):
            if now < due:
                continue
            del self._failsafe_land_s[i]
            if int(self.model.mode[i]) not in (_GROUND, _LAND):
                self.land(i, now)
                events.append((i, "battery_land"))

    def _auto_disarm(self, now: float, events: list[tuple[int, str]]) -> None:
        m = self.model
        p = self.params
        for i in sorted(self._disarm_watch):
            if int(m.mode[i]) != _GROUND or not m.armed[i]:
                continue
            landed_s = self.landed_s.item(i)
            if not math.isnan(landed_s):
                if p["COM_DISARM_LAND"] > 0 and now - landed_s >= p["COM_DISARM_LAND"]:
                    self._auto_disarmed(i, "auto_disarm_landed", events)
            elif (
                not self.took_off[i]
                and p["COM_DISARM_PRFLT"] > 0
                and now - self.armed_s.item(i) >= p["COM_DISARM_PRFLT"]
            ):
                self._auto_disarmed(i, "auto_disarm_preflight", events)

    def _auto_disarmed(self, i: int, event: str, events: list[tuple[int, str]]) -> None:
        self.model.disarm(i)
        self._disarm_watch.discard(i)
        self._failsafe_land_s.pop(i, None)
        events.append((i, event))
