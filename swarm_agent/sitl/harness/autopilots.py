"""Each UAV's autopilot process — ``autopilot-sim``, a PX4 SIH instance or ArduCopter SITL —
with its ports and, for PX4 and ArduCopter, the MAVLink observer writing the ground truth."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from swarm_agent.core.geo import Origin
from swarm_agent.sitl.harness.options import SitlError, SitlOptions
from swarm_agent.sitl.harness.ports import port_free
from swarm_agent.sitl.harness.processes import Child
from swarm_agent.sitl.harness.slots import UavSlot

if TYPE_CHECKING:
    from swarm_agent.sitl.px4 import MavlinkObserver


def check_available(options: SitlOptions, n_uavs: int) -> None:
    """SitlError when the chosen autopilot cannot fly this run (no build; PX4: too many UAVs)."""
    if options.autopilot == "px4":
        from swarm_agent.sitl.px4 import MAX_INSTANCES, px4_unavailable_reason

        reason = px4_unavailable_reason(options.px4_build)
        if reason is not None:
            raise SitlError(reason)
        if n_uavs > MAX_INSTANCES:
            raise SitlError(f"PX4 SITL runs at most {MAX_INSTANCES} UAVs, got {n_uavs}")
    if options.autopilot == "ardupilot":
        from swarm_agent.sitl.ardupilot import ardupilot_unavailable_reason

        reason = ardupilot_unavailable_reason(options.ardupilot_build)
        if reason is not None:
            raise SitlError(reason)


def ports_needed(autopilot: str, n_uavs: int) -> int:
    """Free ports the autopilots take beside the radio's: one per UAV (``autopilot-sim``,
    ArduCopter) and the observer's (ArduCopter); PX4's are fixed."""
    return {"sim": n_uavs, "px4": 0, "ardupilot": n_uavs + 1}[autopilot]


def vehicle_url(autopilot: str, index: int, ports: Sequence[int]) -> str:
    """The MAVLink URL on which the agent of UAV ``index`` (0-based) hears its autopilot."""
    if autopilot in ("sim", "ardupilot"):
        return f"udpin://127.0.0.1:{ports[1 + index]}"
    from swarm_agent.sitl.px4 import API_PORT_BASE

    return f"udpin://0.0.0.0:{API_PORT_BASE + index}"


def _console(out_dir: Path, slot: UavSlot) -> Path:
    return out_dir / "logs" / f"autopilot{slot.id}.out"


def start_sim_autopilot(
    slot: UavSlot, origin: Origin, params: Mapping[str, float], out_dir: Path
) -> Child:
    """``swarm-agent autopilot-sim`` for ``slot``, writing its ground truth itself."""
    o = origin
    port = int(slot.vehicle_url.rsplit(":", 1)[1])
    argv = [
        sys.executable,
        "-m",
        "swarm_agent",
        "autopilot-sim",
        "--connect",
        f"udpout://127.0.0.1:{port}",
        "--sysid",
        str(slot.sysid),
        # "=" form: a negative value would otherwise read as an option.
        f"--origin={o.lat_deg!r},{o.lon_deg!r},{o.alt_amsl_m!r}",
        f"--start={float(slot.spec.start[0])!r},{float(slot.spec.start[1])!r}",
        "--truth-log",
        str(slot.truth_log),
        f"--gps-hacc={float(slot.params.gps_hacc_m)!r}",
    ]
    for name, value in params.items():
        argv += ["--param", f"{name}={value!r}"]
    return Child(f"autopilot{slot.id}", argv, output=_console(out_dir, slot))


def px4_observer(slots: Sequence[UavSlot], origin: Origin) -> MavlinkObserver:
    """The observer on PX4's GCS port; SitlError if PX4's fixed ports are taken."""
    from swarm_agent.sitl.px4 import GCS_PORT, MavlinkObserver

    busy = [p for p in [GCS_PORT, *(14540 + s.index for s in slots)] if not port_free(p)]
    if busy:
        raise SitlError(f"PX4 SITL ports {busy} are in use (another SITL run or PX4?)")
    return MavlinkObserver(
        f"udpin://0.0.0.0:{GCS_PORT}",
        origin,
        {s.sysid: s.truth_log for s in slots},
    )


def start_px4_autopilot(
    slot: UavSlot, build: Path, origin: Origin, params: Mapping[str, float], out_dir: Path
) -> Child:
    """A PX4 SIH instance for ``slot`` in a fresh working directory under ``out_dir/px4``."""
    from swarm_agent.sitl.px4 import Px4Instance

    workdir = out_dir / "px4" / f"instance_{slot.index}"
    if workdir.exists():
        shutil.rmtree(workdir)  # stale parameters would override ours
    workdir.mkdir(parents=True)
    home = origin.to_geodetic(float(slot.spec.start[0]), float(slot.spec.start[1]), 0.0)
    inst = Px4Instance(slot.index, build, workdir, home, params=params)
    return Child(
        f"px4-{slot.index}",
        inst.argv(),
        output=_console(out_dir, slot),
        env=inst.env(),
        cwd=workdir,
    )


def ardupilot_observer(
    slots: Sequence[UavSlot], origin: Origin, observer_port: int
) -> MavlinkObserver:
    """The observer every ArduCopter instance also streams to (on ``observer_port``)."""
    from swarm_agent.sitl.px4 import MavlinkObserver

    return MavlinkObserver(
        f"udpin://127.0.0.1:{observer_port}",
        origin,
        {s.sysid: s.truth_log for s in slots},
    )


def start_ardupilot_autopilot(
    slot: UavSlot,
    build: Path,
    origin: Origin,
    params: Mapping[str, float],
    out_dir: Path,
    observer_port: int,
) -> Child:
    """ArduCopter SITL for ``slot`` in a fresh working directory under ``out_dir/ardupilot``."""
    from swarm_agent.sitl.ardupilot import ArduPilotInstance

    workdir = out_dir / "ardupilot" / f"instance_{slot.index}"
    if workdir.exists():
        shutil.rmtree(workdir)  # eeprom.bin keeps the parameters of an earlier run
    workdir.mkdir(parents=True)
    home = origin.to_geodetic(float(slot.spec.start[0]), float(slot.spec.start[1]), 0.0)
    inst = ArduPilotInstance(
        slot.index,
        build,
        workdir,
        home,
        agent_port=int(slot.vehicle_url.rsplit(":", 1)[1]),
        observer_port=observer_port,
        params=params,
    )
    inst.params_file.write_text(inst.params_text(), encoding="utf-8")
    return Child(
        f"arducopter-{slot.index}", inst.argv(), output=_console(out_dir, slot), cwd=workdir
    )
