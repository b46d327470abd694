"""The mission profile each agent process flies: one TOML document per UAV of the run
plan."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarm_agent.config.plan import UavPlan
from swarm_agent.core.geo import Origin


def profile_document(
    origin: Origin,
    uav: UavPlan,
    *,
    vehicle_url: str,
    radio_url: str,
    key_file: Path,
    log_dir: Path,
    ready_timeout_s: float = 60.0,
    autopilot: str = "auto",
) -> dict[str, Any]:
    """The mission profile (as a TOML document) of one UAV of a run's plan
    (``config.plan``): its origin, goals, behaviour keys as set (numbers and names) and
    safety limits."""
    return {
        "uav": {"id": uav.id, "flock": uav.flock, "name": f"uav{uav.id}"},
        "vehicle": {"url": vehicle_url, "autopilot": autopilot},
        "radio": {"url": radio_url},
        "security": {"key_file": str(key_file)},
        "mission": {
            "origin": {
                "lat_deg": origin.lat_deg,
                "lon_deg": origin.lon_deg,
                "alt_amsl_m": origin.alt_amsl_m,
            },
            "goals": [list(g) for g in uav.goals_ne],
            "auto_start": False,
            "land_at_end": True,
        },
        "behaviour": dict(uav.behaviour),
        "safety": {
            "geofence_radius_m": uav.geofence_radius_m,
            "min_altitude_m": uav.min_altitude_m,
            "max_altitude_m": uav.max_altitude_m,
            "ready_timeout_s": float(ready_timeout_s),
        },
        "logging": {"dir": str(log_dir), "console": False, "telemetry_hz": 5.0},
    }
