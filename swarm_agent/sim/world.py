"""The simulated world: vehicles, GPS receivers and the radio medium on one event loop.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pymap3d

from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.sim import SimRadio
from swarm_agent.sim.channel import SharedChannel, airtime_s
from swarm_agent.sim.models import (
    FloatArray,
    GpsArrayModel,
    GpsParams,
    RadioLossModel,
    VehicleArrayModel,
    VehicleLimits,
)
from swarm_agent.sim.px4_rules import Px4Rules
from swarm_agent.sim.vehicle import SimVehicle
from swarm_agent.vehicles.sim_url import parse_url


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """One simulated UAV: who it is, where it starts, how it flies."""

    id: int
    start_ne: tuple[float, float] = (0.0, 0.0)
    """Start position, metres north/east of the origin (on the ground)."""
    ground_down_m: float = 0.0
    """Ground level under the start, NED down (0: the origin's altitude)."""
    gps_hacc_m: float = 1.0
    """GPS horizontal accuracy (DRMS) of this UAV's receiver."""
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    battery_pct: float = 100.0


@dataclass(frozen=True, slots=True)
class WorldSample:
    """Ground truth of all vehicles at one instant (loop time ``time_s``)."""

    time_s: float
    ids: tuple[int, ...]
    position_ned: FloatArray
    """(N, 3) true positions."""
    velocity_ned: FloatArray
    """(N, 3) true velocities."""
    flight_modes: tuple[str, ...]

    def rows(
        self,
    ) -> Iterator[tuple[float, int, tuple[float, float, float], tuple[float, float, float], str]]:
        """``(t, id, true ned, true vel, flight mode)`` per vehicle."""
        for k, uav in enumerate(self.ids):
            p = self.position_ned[k]
            v = self.velocity_ned[k]
            yield (
                self.time_s,
                uav,
                (float(p[0]), float(p[1]), float(p[2])),
                (float(v[0]), float(v[1]), float(v[2])),
                self.flight_modes[k],
            )


@dataclass
class MediumStats:
    """What the simulated radio medium did (the simulator sees every loss)."""

    frames: int = 0
    """Frames broadcast."""
    delivered: int = 0
    """Frame copies handed to an open receiver."""
    lost: int = 0
    """Frame copies the loss model dropped on the way to an open receiver."""


class NedToGeodetic:
    """``pymap3d.ned2geodetic`` for arrays of points around one fixed origin, without
    its per-call set-up and its checks for points on the polar axis.

    The same formulas in the same order as pymap3d 3.x (``enu2ecef``, then You's
    closed-form ``ecef2geodetic``), so the results are identical, at a fifth of the
    cost for a few vehicles. Origins within a degree of a pole go to pymap3d itself.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, h0_m: float) -> None:
        self.origin = (lat0_deg, lon0_deg, h0_m)
        self.near_pole = not abs(lat0_deg) < 89.0
        ell = pymap3d.Ellipsoid.from_name("wgs84")
        self.a = ell.semimajor_axis
        self.b = ell.semiminor_axis
        self.E = np.sqrt(self.a**2 - self.b**2)
        lat0 = np.radians(lat0_deg)
        lon0 = np.radians(lon0_deg)
        self.sin_lat0, self.cos_lat0 = np.sin(lat0), np.cos(lat0)
        self.sin_lon0, self.cos_lon0 = np.sin(lon0), np.cos(lon0)
        self.x0, self.y0, self.z0 = pymap3d.geodetic2ecef(lat0_deg, lon0_deg, h0_m, ell)

    def __call__(self, ned: FloatArray) -> FloatArray:
        """(N, 3) NED positions → (N, 3) rows of latitude °, longitude °, altitude m."""
        if self.near_pole:
            lat, lon, h = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], *self.origin)
            return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(h)], axis=1)
        north, east, up = ned[:, 0], ned[:, 1], -ned[:, 2]
        a, b, E = self.a, self.b, self.E
        t = self.cos_lat0 * up - self.sin_lat0 * north
        w = self.sin_lat0 * up + self.cos_lat0 * north
        x = self.x0 + (self.cos_lon0 * t - self.sin_lon0 * east)
        y = self.y0 + (self.sin_lon0 * t + self.cos_lon0 * east)
        z = self.z0 + w
        r = np.sqrt(x**2 + y**2 + z**2)
        u = np.sqrt(0.5 * (r**2 - E**2) + 0.5 * np.hypot(r**2 - E**2, 2 * E * z))
        hxy = np.hypot(x, y)
        huE = np.hypot(u, E)
        beta = np.arctan(huE / u * z / hxy)
        beta += ((b * u - a * huE + E**2) * np.sin(beta)) / (
            a * huE * 1 / np.cos(beta) - E**2 * np.cos(beta)
        )
        out = np.empty((ned.shape[0], 3))
        out[:, 0] = np.degrees(np.arctan(a / b * np.tan(beta)))
        out[:, 1] = np.degrees(np.arctan2(y, x))
        alt = np.hypot(z - b * np.sin(beta), hxy - a * np.cos(beta))
        inside = x**2 / a**2 + y**2 / a**2 + z**2 / b**2 < 1
        out[:, 2] = np.where(inside, -alt, alt)
        return out


def _default_specs(n: int) -> list[VehicleSpec]:
    # A square grid 10 m apart, so that N vehicles never start on top of each other.
    side = max(1, math.ceil(math.sqrt(n)))
    return [
        VehicleSpec(id=k + 1, start_ne=(10.0 * (k // side), 10.0 * (k % side))) for k in range(n)
    ]


def _checked_specs(
    vehicles: int | Sequence[VehicleSpec],
    origin: tuple[float, float, float],
    physics_hz: float,
    sample_hz: float,
) -> list[VehicleSpec]:
    """``SimWorld``'s arguments checked; its vehicles' specs."""
    if isinstance(vehicles, bool):
        raise ValueError("vehicles: expected a count or a list of VehicleSpec")
    if isinstance(vehicles, int):
        if vehicles < 1:
            raise ValueError(f"vehicles: need at least one, got {vehicles}")
        specs = _default_specs(vehicles)
    else:
        specs = list(vehicles)
        if not specs:
            raise ValueError("vehicles: need at least one VehicleSpec")
        if not all(isinstance(s, VehicleSpec) for s in specs):
            raise ValueError("vehicles: expected a count or a list of VehicleSpec")
    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        raise ValueError(f"vehicles: duplicate UAV ids in {ids}")
    if len(origin) != 3 or not all(math.isfinite(x) for x in origin):
        raise ValueError(f"origin: expected (latitude, longitude, altitude), got {origin!r}")
    if not (-90.0 <= origin[0] <= 90.0 and -180.0 <= origin[1] <= 180.0):
        raise ValueError(f"origin: latitude/longitude out of range: {origin!r}")
    if not (math.isfinite(physics_hz) and physics_hz > 0):
        raise ValueError(f"physics_hz: must be > 0, got {physics_hz}")
    if not (math.isfinite(sample_hz) and sample_hz > 0):
        raise ValueError(f"sample_hz: must be > 0, got {sample_hz}")
    for s in specs:
        if not all(math.isfinite(x) for x in (*s.start_ne, s.ground_down_m)):
            raise ValueError(f"UAV {s.id}: start and ground must be finite")
        if not 0.0 <= s.battery_pct <= 100.0:
            raise ValueError(f"UAV {s.id}: battery_pct must be within 0..100")
    return specs


class SimWorld:
    """N simulated UAVs, their GPS and one shared radio medium.

    ``vehicles`` is a count (UAVs 1..N on a 10 m grid) or a list of ``VehicleSpec``.
    ``origin`` is the mission origin (latitude °, longitude °, altitude AMSL m).
    ``seed`` fixes every random draw (GPS, gusts, radio loss and latency), each from
    its own stream, so the same seed and the same inputs give the same run.
    ``gps`` is ``"measured"`` (the SPEC §8 receiver) or ``"ideal"``;
    ``packet_loss`` is ``"none"``, ``"xbee"`` or a probability (``RadioLossModel``).
    ``radio_channel`` is ``"shared"`` (one 802.15.4 channel with airtime, CSMA-CA and
    collisions, ``swarm_agent.sim.channel``, on top of the loss model), ``"off"`` (the
    loss model alone) or ``None``: shared for ``"xbee"``, off otherwise.
    Samples of the ground truth are taken at ``sample_hz`` and passed to listeners
    (``add_listener``) and, if ``keep_history``, appended to ``history``.
    Every vehicle's autopilot follows PX4's rules (``px4``, ``swarm_agent.sim.px4_rules``)
    with PX4's parameters, changed by ``px4_params``.
    """

    def __init__(
        self,
        vehicles: int | Sequence[VehicleSpec],
        origin: tuple[float, float, float],
        seed: int = 0,
        *,
        gps: str = "measured",
        packet_loss: str | float = "none",
        physics_hz: float = 50.0,
        sample_hz: float = 10.0,
        keep_history: bool = True,
        wind_ne_mps: tuple[float, float] = (0.0, 0.0),
        gust_std_mps: float = 0.0,
        radio_range_m: float = 100.0,
        radio_latency_s: float = 0.005,
        radio_jitter_s: float = 0.001,
        gps_params: GpsParams | None = None,
        radio_channel: str | None = None,
        px4_params: Mapping[str, float] | None = None,
    ) -> None:
        specs = _checked_specs(vehicles, origin, physics_hz, sample_hz)
        self.specs = specs
        self.ids: tuple[int, ...] = tuple(s.id for s in specs)
        self.n = len(specs)
        self.origin = (float(origin[0]), float(origin[1]), float(origin[2]))
        self.seed = seed
        self.dt = 1.0 / physics_hz
        self.sample_period = 1.0 / sample_hz
        streams = np.random.SeedSequence(seed).spawn(4)
        self._rng_vehicle = np.random.default_rng(streams[0])
        self._rng_gps = np.random.default_rng(streams[1])
        self._rng_radio = np.random.default_rng(streams[2])
        start = np.array([(s.start_ne[0], s.start_ne[1], s.ground_down_m) for s in specs])
        self.vehicles = VehicleArrayModel(
            start,
            [s.limits for s in specs],
            rng=self._rng_vehicle,
            wind_ne_mps=wind_ne_mps,
            gust_std_mps=gust_std_mps,
        )
        self.gps = GpsArrayModel(
            self.n,
            rng=self._rng_gps,
            hacc_m=[s.gps_hacc_m for s in specs],
            mode=gps,
            params=gps_params or GpsParams(),
        )
        self._init_radio(
            packet_loss, radio_channel, radio_range_m, radio_latency_s, radio_jitter_s, streams[3]
        )
        self.px4 = Px4Rules(self.vehicles, px4_params, battery_pct=[s.battery_pct for s in specs])
        self.keep_history = keep_history
        self._init_bookkeeping()

    def _init_radio(
        self,
        packet_loss: str | float,
        radio_channel: str | None,
        range_m: float,
        latency_s: float,
        jitter_s: float,
        channel_seed: np.random.SeedSequence,
    ) -> None:
        """The radio medium: the loss model and, on top of it if asked for, the shared channel."""
        self.radio_model = RadioLossModel(
            packet_loss, range_m=range_m, latency_s=latency_s, jitter_s=jitter_s
        )
        if radio_channel not in (None, "shared", "off"):
            raise ValueError(
                f"radio_channel: expected 'shared', 'off' or None, got {radio_channel!r}"
            )
        if radio_channel is None:
            radio_channel = "shared" if packet_loss == "xbee" else "off"
        # Its own stream (the fourth): the loss and latency draws stay those of the
        # loss model alone, so switching the channel on changes nothing else.
        self._rng_channel = np.random.default_rng(channel_seed)
        self.channel: SharedChannel | None = None
        if radio_channel == "shared":
            self.channel = SharedChannel(
                self.n,
                now=self._loop_time,
                call_later=self._call_later,
                positions=lambda: self.vehicles.pos,
                deliver=self._deliver,
                rng=self._rng_channel,
                range_m=range_m,
                host_jitter_s=self.dt,
            )

    def _init_bookkeeping(self) -> None:
        """The run's own state: history, listeners, handles, failures, caches and watchers."""
        self.history: list[WorldSample] = []
        self.medium_stats = MediumStats()
        self._listeners: list[Callable[[WorldSample], None]] = []
        self._t0: float | None = None
        self._samples_taken = 0
        self._running = False
        self._link_dead = np.zeros(self.n, dtype=np.bool_)
        self._radio_dead = np.zeros(self.n, dtype=np.bool_)
        self._radio_open = np.zeros(self.n, dtype=np.bool_)
        self._vehicle_handles: dict[int, SimVehicle] = {}
        self._to_geodetic = NedToGeodetic(*self.origin)
        self._reported_cache: (
            tuple[float, float, tuple[FloatArray, FloatArray, FloatArray]] | None
        ) = None
        self._radio_handles: dict[int, SimRadio] = {}
        # Vehicle i -> (its mode when the watch began, future) of ``mode_change`` callers.
        self._mode_watchers: dict[int, list[tuple[int, asyncio.Future[None]]]] = {}
        self._fresh_watchers: list[int] = []
        self._modes_seen = self.vehicles.mode.copy()

    # -- handles ---------------------------------------------------------------------
    def _index(self, i: int) -> int:
        if not isinstance(i, int) or not 0 <= i < self.n:
            raise IndexError(f"vehicle index must be 0..{self.n - 1}, got {i!r}")
        return i

    def index_of(self, uav_id: int) -> int:
        """Index of the UAV with id ``uav_id``."""
        try:
            return self.ids.index(uav_id)
        except ValueError:
            raise KeyError(f"no UAV with id {uav_id} (ids: {list(self.ids)})") from None

    def vehicle(self, i: int) -> SimVehicle:
        """The ``Vehicle`` handle of vehicle ``i`` (the same object on every call)."""
        i = self._index(i)
        if i not in self._vehicle_handles:
            self._vehicle_handles[i] = SimVehicle(self, i)
        return self._vehicle_handles[i]

    def radio(self, i: int) -> SimRadio:
        """The ``Radio`` handle of vehicle ``i`` (the same object on every call)."""
        i = self._index(i)
        if i not in self._radio_handles:
            self._radio_handles[i] = SimRadio(self, i)
        return self._radio_handles[i]

    def add_listener(self, callback: Callable[[WorldSample], None]) -> None:
        """Call ``callback(sample)`` at every ground-truth sample (``sample_hz``)."""
        self._listeners.append(callback)

    # -- faults ------------------------------------------------------------------------
    def kill_link(self, i: int) -> None:
        """Lose the flight-controller link of vehicle ``i``: telemetry stops, commands fail.

        The vehicle itself flies on (and falls back to HOLD once setpoints stop).
        """
        self._link_dead[self._index(i)] = True
        self.wake(i)

    def kill_radio(self, i: int) -> None:
        """Vehicle ``i``'s radio dies: it neither sends nor receives; ``healthy`` is False."""
        self._radio_dead[self._index(i)] = True

    def link_ok(self, i: int) -> bool:
        return not bool(self._link_dead[i])

    def radio_alive(self, i: int) -> bool:
        return not bool(self._radio_dead[i])

    @property
    def battery(self) -> FloatArray:
        """Battery remaining of every vehicle, percent."""
        return self.px4.battery_pct

    # -- time ------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._running

    @property
    def started(self) -> bool:
        """True once ``run()`` has begun (model time is mapped onto the loop clock)."""
        return self._t0 is not None

    @property
    def time_s(self) -> float:
        """Loop time of the last physics step."""
        return (self._t0 or 0.0) + self.vehicles.time_s

    def model_time(self, loop_time: float) -> float:
        return loop_time - (self._t0 or 0.0)

    async def run(self) -> None:
        """Step the physics at ``physics_hz`` on the running loop until cancelled."""
        if self._running:
            raise RuntimeError("SimWorld.run() is already running")
        loop = asyncio.get_running_loop()
        self._running = True
        # Model time continues where it stopped if run() is started again.
        self._t0 = loop.time() - self.vehicles.time_s
        if self._samples_taken == 0:
            self._publish()
        next_t = loop.time()
        try:
            while True:
                next_t += self.dt
                delay = next_t - loop.time()
                await asyncio.sleep(delay if delay > 0 else 0)
                self.step()
        finally:
            self._running = False
            for i in list(self._mode_watchers):
                self.wake(i)

    def step(self) -> None:
        """One physics step of ``1/physics_hz`` (``run()`` calls this; tests may too)."""
        dt = self.dt
        vehicles = self.vehicles
        self.px4.step(vehicles.time_s + dt, dt, None if self.gps.ideal else self.gps.offset)
        self.gps.step(dt, vehicles.pos, vehicles.vel)
        if vehicles.time_s + 0.5 * dt >= self._samples_taken * self.sample_period:
            self._publish()
        if self._mode_watchers:
            self._check_modes()

    def mode_change(self, i: int) -> asyncio.Future[None]:
        """A future that resolves after the first physics step that leaves vehicle ``i``
        in another flight mode than now, or at ``wake(i)`` (its link died, it was
        closed, the world stopped). Waiting on it replaces polling the mode every step.
        """
        future = asyncio.get_running_loop().create_future()
        mode = int(self.vehicles.mode[self._index(i)])
        self._mode_watchers.setdefault(i, []).append((mode, future))
        self._fresh_watchers.append(i)
        return future

    def wake(self, i: int) -> None:
        """Resolve every ``mode_change(i)`` future now."""
        for _, future in self._mode_watchers.pop(i, ()):
            if not future.done():
                future.set_result(None)

    def _check_modes(self) -> None:
        # A watcher kept at the last check saw the mode of then; so only vehicles whose
        # mode changed since, and watchers added since, need looking at.
        mode = self.vehicles.mode
        changed = np.flatnonzero(mode != self._modes_seen).tolist()
        self._modes_seen = mode.copy()
        fresh, self._fresh_watchers = self._fresh_watchers, []
        for i in sorted({*changed, *fresh}):
            watchers = self._mode_watchers.get(i)
            if watchers is None:
                continue
            now = int(mode[i])
            kept = []
            for before, future in watchers:
                if future.done():  # its waiter was cancelled
                    continue
                if now != before:
                    future.set_result(None)
                else:
                    kept.append((before, future))
            if kept:
                self._mode_watchers[i] = kept
            else:
                del self._mode_watchers[i]

    def _publish(self) -> None:
        self._samples_taken += 1
        if self.keep_history or self._listeners:
            sample = self.sample()
            if self.keep_history:
                self.history.append(sample)
            for callback in self._listeners:
                callback(sample)

    def sample(self) -> WorldSample:
        """Ground truth now."""
        return WorldSample(
            time_s=self.time_s,
            ids=self.ids,
            position_ned=self.vehicles.pos.copy(),
            velocity_ned=self.vehicles.vel.copy(),
            flight_modes=self.px4.flight_modes(),
        )

    def reported(self, now: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """What every receiver reports at loop time ``now``: NED positions (N, 3),
        NED velocities (N, 3) and geodetic ``(lat, lon, alt)`` rows (N, 3).

        Computed once per instant for all vehicles (one vectorised conversion)
        and cached, as all telemetry streams tick on the same grid.
        """
        cache = self._reported_cache
        if cache is not None and cache[0] == now and cache[1] == self.vehicles.time_s:
            return cache[2]
        pos = self.gps.reported_all(self.model_time(now))
        value = (pos, self.gps.fix_vel.copy(), self._to_geodetic(pos))
        self._reported_cache = (now, self.vehicles.time_s, value)
        return value

    def reported_row(self, i: int, now: float) -> tuple[list[float], list[float], list[float]]:
        """Row ``i`` of ``reported(now)`` as Python floats: NED position, NED velocity,
        ``(lat, lon, alt)``."""
        pos, vel, geo = self.reported(now)
        return pos[i].tolist(), vel[i].tolist(), geo[i].tolist()

    def flight_mode(self, i: int) -> str:
        return self.px4.flight_mode(i)

    # -- radio medium ------------------------------------------------------------------
    def radio_opened(self, i: int) -> None:
        self._radio_open[i] = True

    def radio_closed(self, i: int) -> None:
        self._radio_open[i] = False

    @staticmethod
    def _loop_time() -> float:
        return asyncio.get_running_loop().time()

    @staticmethod
    def _call_later(delay: float, callback: Callable[..., None], *args: object) -> None:
        asyncio.get_running_loop().call_later(delay, callback, *args)

    def broadcast(self, sender: int, frame: bytes) -> None:
        """Deliver ``frame`` from radio ``sender`` to the others after the radio latency.

        The loss model decides per receiver from the true distance at sending time.
        With the shared channel the frame then waits for the channel (CSMA-CA), goes
        on air and reaches those receivers where no other frame overlapped it, the
        radio latency less its airtime after it ends.
        """
        self.medium_stats.frames += 1
        pos = self.vehicles.pos
        listening = self._radio_open & ~self._radio_dead
        listening[sender] = False
        delivered = self.radio_model.delivered(pos[sender], pos, self._rng_radio) & listening
        idx = np.flatnonzero(delivered)
        self.medium_stats.lost += int(np.count_nonzero(listening)) - idx.size
        if self.channel is not None:
            # On air even when no one can decode it; the latency draw as without it.
            delay = self.radio_model.latency(self._rng_radio) if idx.size else 0.0
            self.channel.submit(sender, frame, idx, delay - airtime_s(len(frame)))
            return
        if idx.size == 0:
            return
        delay = self.radio_model.latency(self._rng_radio)
        asyncio.get_running_loop().call_later(delay, self._deliver, frame, idx.tolist())

    def _deliver(self, frame: bytes, receivers: list[int]) -> None:
        handles = self._radio_handles
        for i in receivers:
            radio = handles.get(i)
            if radio is not None and radio.push(frame):
                self.medium_stats.delivered += 1


def open_sim_vehicle(
    url: str,
    origin: tuple[float, float, float],
    params: BehaviourParams | Mapping[str, float] | None = None,
) -> SimVehicle:
    """A vehicle in a private one-vehicle world; its physics starts on ``connect()``.

    ``params`` supplies ``max_accel_mps2``, ``jerk_mps3`` and ``gps_hacc_m``.
    """
    options = parse_url(url)
    if params is None:
        params = BehaviourParams()
    elif not isinstance(params, BehaviourParams):
        params = BehaviourParams().replace(**dict(params))
    spec = VehicleSpec(
        id=options["id"],
        start_ne=options["start"],
        gps_hacc_m=params.gps_hacc_m,
        limits=VehicleLimits(max_accel_mps2=params.max_accel_mps2, jerk_mps3=params.jerk_mps3),
    )
    world = SimWorld([spec], origin, options["seed"], gps=options["gps"], keep_history=False)
    return SimVehicle(world, 0, owns_world=True)
