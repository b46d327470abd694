"""PX4 SITL with SIH (PX4's built-in, headless physics) as the autopilot of a SITL run:
find a PX4 build, describe one ``bin/px4`` instance per UAV, watch their positions.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from swarm_agent.core.geo import Origin

PX4_BUILD_ENV = "SWARM_AGENT_PX4_BUILD"
"""Environment variable naming a PX4 SITL build directory."""
DEFAULT_BUILDS = (
    Path("~/PX4-Autopilot/build/px4_sitl_default"),
    Path("~/PX4-Autopilot/build/px4_sitl_sih"),
)
SIH_MODEL = "sihsim_quadx"
SIH_AUTOSTART = 10040
API_PORT_BASE = 14540
"""Instance K sends its offboard/API link to this + K."""
GCS_PORT = 14550
"""Every instance sends its GCS link here."""
MAX_INSTANCES = 10
"""PX4's API ports 14540..14549."""

#: Failsafe and timing parameters for SITL without RC or ground station.
SITL_PARAMS: dict[str, float] = {
    "NAV_RCL_ACT": 0,
    "NAV_DLL_ACT": 0,
    "COM_RCL_EXCEPT": 4,
    "COM_OF_LOSS_T": 1.0,
    "COM_OBL_RC_ACT": 5,
    "COM_DISARM_PRFLT": 60.0,
}
#: Tuning for SIH's airframe: its drag needs a stronger horizontal velocity integrator
#: (PX4's default 0.4) to hold the set speed in offboard (docs/decisions.md).
SIH_PARAMS: dict[str, float] = {"MPC_XY_VEL_I_ACC": 2.0}


def find_px4_build(explicit: Path | None = None) -> Path | None:
    """The PX4 build to use: ``explicit``, else ``$SWARM_AGENT_PX4_BUILD``, else the first
    default that has ``bin/px4``; None when there is none."""
    if explicit is not None:
        return explicit.expanduser()
    env = os.environ.get(PX4_BUILD_ENV)
    if env:
        return Path(env).expanduser()
    for candidate in DEFAULT_BUILDS:
        path = candidate.expanduser()
        if (path / "bin" / "px4").is_file():
            return path
    return None


def px4_build_problem(build: Path) -> str | None:
    """Why ``build`` cannot run SIH instances, or None when it can."""
    px4 = build / "bin" / "px4"
    if not build.is_dir():
        return f"PX4 build directory {build} does not exist"
    if not (px4.is_file() and os.access(px4, os.X_OK)):
        return f"no executable {px4} (build PX4 first: make px4_sitl_default)"
    airframes = build / "etc" / "init.d-posix" / "airframes"
    if airframes.is_dir() and not any(airframes.glob(f"*_{SIH_MODEL}")):
        return f"PX4 build {build} has no SIH airframe {SIH_MODEL} (PX4 >= 1.14 needed)"
    return None


def px4_unavailable_reason(explicit: Path | None = None) -> str | None:
    """None when a usable PX4 SITL build is found, else why not (for skips and errors)."""
    build = find_px4_build(explicit)
    if build is None:
        where = ", ".join(str(p) for p in DEFAULT_BUILDS)
        return (
            f"PX4 SITL is not installed: set {PX4_BUILD_ENV} or pass --px4-build "
            f"(looked in {where})"
        )
    return px4_build_problem(build)


def _param_type(build: Path, name: str) -> str | None:
    """The type (INT32/FLOAT) a build's parameter metadata gives ``name``, if found."""
    xml = build / "parameters.xml"
    if xml.is_file():
        text = xml.read_text(encoding="utf-8", errors="replace")
        m = re.search(rf'<parameter\s+name="{name}"[^>]*?\stype="(\w+)"', text)
        if m:
            return m.group(1).upper()
    js = build / "parameters.json"
    if js.is_file():
        with contextlib.suppress(ValueError, OSError):
            doc = json.loads(js.read_text(encoding="utf-8"))
            for group in doc.get("parameters", []):
                if isinstance(group, dict) and group.get("name") == name:
                    return str(group.get("type", "")).upper() or None
    return None


def sih_home_env(build: Path, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> dict[str, str]:
    """``PX4_HOME_*`` for a home at the given point, in the units this build's SIH wants."""
    kind = _param_type(build, "SIH_LOC_LAT0")
    if kind == "FLOAT":
        lat, lon = f"{lat_deg:.7f}", f"{lon_deg:.7f}"
    else:  # INT32 in 1e-7 degrees (PX4 up to 1.16), also when the metadata is missing
        lat, lon = str(round(lat_deg * 1e7)), str(round(lon_deg * 1e7))
    return {"PX4_HOME_LAT": lat, "PX4_HOME_LON": lon, "PX4_HOME_ALT": f"{alt_amsl_m:.2f}"}


#: A position older than this is not recorded (the instance died or the link is gone).
STALE_POSITION_S = 1.0


#: STATUSTEXT severities that always mean trouble in the autopilot itself.
FAULT_SEVERITIES = frozenset({"EMERGENCY", "ALERT"})
#: What PX4 says (STATUSTEXT or console) when the autopilot itself fails: a sensor or
#: the estimator lost, a blind landing or descent, flight termination.
FAULT_PATTERN = re.compile(
    r"(accel|gyro|baro|mag|gps|imu|sensor|ekf|estimat|navigation|position)\S*\b.*"
    r"\b(fail|failed|failure|lost|timeout|invalid)\b"
    r"|\bblind (land|descent)|termination|\bcrash",
    re.IGNORECASE,
)
#: PX4 console lines worth reading: its warnings and errors (``PX4_WARN``/``PX4_ERR``).
CONSOLE_LEVELS = ("WARN", "ERROR", "PANIC")


def autopilot_faults(
    texts: Sequence[tuple[float, str, str]], console: Iterable[str] = ()
) -> list[dict[str, Any]]:
    """The autopilot's own failures, from its STATUSTEXTs ``(t, severity, text)`` and
    its console output: ``{"t_s", "severity", "text"}`` (``t_s`` None for console
    lines). Pre-arm complaints ("Preflight Fail: ...") are not faults."""
    out: list[dict[str, Any]] = []
    for t, severity, text in texts:
        text = text.strip()
        if text.lower().startswith("preflight"):
            continue
        if severity in FAULT_SEVERITIES or FAULT_PATTERN.search(text):
            out.append({"t_s": t, "severity": severity, "text": text})
    for line in console:
        level, _, rest = line.strip().partition(" ")
        rest = rest.strip()
        if level in CONSOLE_LEVELS and FAULT_PATTERN.search(rest):
            if not rest.lower().startswith("preflight") and "preflight fail" not in rest.lower():
                out.append({"t_s": None, "severity": f"console {level}", "text": rest})
    return out


@dataclass(frozen=True)
class Px4Instance:
    """One ``bin/px4`` SIH instance: command line, environment, ports."""

    index: int
    """PX4 instance number K (``-i K``): system id K+1, API port 14540+K."""
    build: Path
    workdir: Path
    home: tuple[float, float, float]
    """Latitude, longitude (degrees) and altitude (m AMSL) of home = the UAV's start."""
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 <= self.index < MAX_INSTANCES:
            raise ValueError(
                f"PX4 instance: index must be 0..{MAX_INSTANCES - 1}, got {self.index}"
            )
        if not all(math.isfinite(v) for v in self.home):
            raise ValueError(f"PX4 instance: home must be finite, got {self.home}")

    @property
    def sysid(self) -> int:
        return self.index + 1

    @property
    def api_port(self) -> int:
        return API_PORT_BASE + self.index

    @property
    def vehicle_url(self) -> str:
        """Where the agent listens for this instance."""
        return f"udpin://0.0.0.0:{self.api_port}"

    def argv(self) -> list[str]:
        return [
            str(self.build / "bin" / "px4"),
            "-i",
            str(self.index),
            "-d",
            str(self.build / "etc"),
        ]

    def env(self, base: Mapping[str, str] | None = None) -> dict[str, str]:
        """The environment: ``base`` (default: ours) without stray PX4 settings, plus SIH."""
        src = os.environ if base is None else base
        env = {k: v for k, v in src.items() if not k.startswith("PX4_")}
        env.update(
            PX4_SIM_MODEL=SIH_MODEL,
            PX4_SIMULATOR="sihsim",
            PX4_SYS_AUTOSTART=str(SIH_AUTOSTART),
            HEADLESS="1",
        )
        env.update(sih_home_env(self.build, *self.home))
        for name, value in {**SITL_PARAMS, **SIH_PARAMS, **self.params}.items():
            env[f"PX4_PARAM_{name}"] = f"{value:g}"
        return env


class MavlinkObserver:
    """Records every autopilot heard on one MAVLink port (a ground station's view) as
    truth-log lines, the format of ``swarm-agent autopilot-sim --truth-log``:
    ``{"t_s", "sysid", "kind": "state", north_m, east_m, down_m, vn_mps, ve_mps,
    vd_mps, mode, armed, in_air}`` at ``rate_hz``, one file per system id.
    ``t_s`` is ``loop.time()``, the clock of the agents' logs."""

    def __init__(
        self,
        url: str,
        origin: Origin,
        paths: Mapping[int, Path],
        *,
        rate_hz: float = 10.0,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.url = url
        self.origin = origin
        self.paths = dict(paths)
        self.period_s = 1.0 / rate_hz
        self.ready = asyncio.Event()
        self.seen: set[int] = set()

    async def run(self) -> None:
        """Record until cancelled."""
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        files: dict[int, IO[str]] = {}
        try:
            await mavsdk.add_any_connection(self.url)
            self.ready.set()
            async with asyncio.TaskGroup() as tg:
                while True:
                    for system in await mavsdk.get_systems():
                        sysid = int(await system.get_system_id())
                        if sysid in self.seen or sysid not in self.paths:
                            continue
                        if not await system.has_autopilot():
                            continue
                        self.seen.add(sysid)
                        self.paths[sysid].parent.mkdir(parents=True, exist_ok=True)
                        files[sysid] = self.paths[sysid].open("w", encoding="utf-8")
                        tg.create_task(
                            self._record(system, sysid, files[sysid]), name=f"obs{sysid}"
                        )
                    await asyncio.sleep(0.2)
        finally:
            for fh in files.values():
                fh.close()
            mavsdk.destroy()

    async def _record(self, system: Any, sysid: int, fh: IO[str]) -> None:
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        tel = TelemetryAsync(system)
        latest: dict[str, Any] = {}
        # ArduPilot sends EXTENDED_SYS_STATE (in_air) in no stream: only when asked.
        with contextlib.suppress(Exception):
            await asyncio.wait_for(tel.set_rate_in_air(2.0), 2.0)

        loop = asyncio.get_running_loop()
        heard: dict[str, float] = {}

        async def follow(name: str, stream: Any) -> None:
            async for item in stream():
                latest[name] = item
                heard[name] = loop.time()

        async def texts() -> None:
            # PX4's own account of trouble (sensor loss, failsafes), for autopilot_faults.
            async for st in tel.subscribe_status_text():
                record = {
                    "t_s": round(loop.time(), 4),
                    "sysid": sysid,
                    "kind": "statustext",
                    "severity": str(getattr(st.type, "name", st.type)),
                    "text": str(st.text),
                }
                fh.write(json.dumps(record) + "\n")
                fh.flush()

        async with asyncio.TaskGroup() as tg:
            tg.create_task(texts(), name=f"obs{sysid}-statustext")
            for name, stream in (
                ("position", tel.subscribe_position),
                ("velocity", tel.subscribe_velocity_ned),
                ("mode", tel.subscribe_flight_mode),
                ("armed", tel.subscribe_armed),
                ("in_air", tel.subscribe_in_air),
            ):
                tg.create_task(follow(name, stream), name=f"obs{sysid}-{name}")
            while True:
                await asyncio.sleep(self.period_s)
                p = latest.get("position")
                # A dead PX4 sends nothing more: record no stale, frozen position for it.
                if p is None or loop.time() - heard["position"] > STALE_POSITION_S:
                    continue
                if float(p.latitude_deg) == 0.0 and float(p.longitude_deg) == 0.0:
                    continue  # ArduPilot reports 0°, 0° until it has a position
                n, e, d = self.origin.to_ned(
                    float(p.latitude_deg), float(p.longitude_deg), float(p.absolute_altitude_m)
                )
                v = latest.get("velocity")
                vel = (
                    (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s)) if v else (0.0,) * 3
                )
                mode = latest.get("mode")
                record = {
                    "t_s": round(loop.time(), 4),
                    "sysid": sysid,
                    "kind": "state",
                    "north_m": round(n, 4),
                    "east_m": round(e, 4),
                    "down_m": round(d, 4),
                    "vn_mps": round(float(vel[0]), 4),
                    "ve_mps": round(float(vel[1]), 4),
                    "vd_mps": round(float(vel[2]), 4),
                    "mode": str(getattr(mode, "name", mode or "UNKNOWN")),
                    "armed": bool(latest.get("armed", False)),
                    "in_air": bool(latest.get("in_air", False)),
                }
                fh.write(json.dumps(record) + "\n")
                fh.flush()
