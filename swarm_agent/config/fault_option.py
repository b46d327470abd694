"""The ``fault=`` option of a radio or vehicle URL, ``KIND:KEY=VALUE,...;KIND:...``, read
into the scenario's checked ``[[fault]]`` specs."""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import TypeAdapter, ValidationError

from swarm_agent.config.errors import from_validation_error
from swarm_agent.config.scenario import FAULT_KINDS, FaultSpec

__all__ = ["RADIO_FAULT_KINDS", "VEHICLE_FAULT_KINDS", "parse_fault_option"]

#: The kinds a radio URL may name (they wrap a ``Radio``).
RADIO_FAULT_KINDS = ("loss", "burst", "latency", "duplicate", "reorder", "silent")
#: The kinds a vehicle URL may name (they wrap a ``Vehicle``).
VEHICLE_FAULT_KINDS = ("gps_glitch", "stale_telemetry", "task_raise")

_ADAPTER: TypeAdapter[list[FaultSpec]] = TypeAdapter(list[FaultSpec])
_HAS_UAV = frozenset(
    get_args(model.model_fields["kind"].annotation)[0]
    for model in get_args(get_args(FaultSpec)[0])
    if "uav" in model.model_fields
)


def _option_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text.strip()


def parse_fault_option(
    text: str,
    source: str = "fault option",
    *,
    uav: int | None = None,
    on: Literal["radio", "vehicle"] | None = None,
) -> list[FaultSpec]:
    """``KIND:KEY=VALUE,KEY=VALUE;KIND:...`` → fault specs; ``ValueError`` naming
    ``source``, the fault and the field on bad input.

    ``uav`` is the default of the ``uav`` field of the kinds that have one. ``on``: the
    URL the option belongs to; only its kinds are allowed, and on a vehicle URL ``uav``
    is not a key (its faults hit that vehicle: ``uav`` is filled in).
    """
    allowed = {"radio": RADIO_FAULT_KINDS, "vehicle": VEHICLE_FAULT_KINDS}.get(on or "")
    specs: list[FaultSpec] = []
    for n, part in enumerate(p for p in text.split(";") if p.strip()):
        kind, _, rest = part.partition(":")
        kind = kind.strip()
        if kind not in FAULT_KINDS:
            raise ValueError(
                f"{source}: fault[{n}].kind: unknown fault kind {kind!r} "
                f"(one of {', '.join(sorted(allowed) if allowed else FAULT_KINDS)})"
            )
        if allowed is not None and kind not in allowed:
            raise ValueError(
                f"{source}: fault[{n}].kind: {kind!r} is not a {on} fault (on a {on} "
                f"URL: {', '.join(sorted(allowed))})"
            )
        table: dict[str, Any] = {"kind": kind}
        if uav is not None and kind in _HAS_UAV:
            table["uav"] = uav
        for item in (i for i in rest.split(",") if i.strip()):
            key, eq, value = item.partition("=")
            key = key.strip()
            if not eq or not key:
                raise ValueError(f"{source}: fault[{n}]: expected KEY=VALUE, got {item!r}")
            if on == "vehicle" and key == "uav":
                raise ValueError(
                    f"{source}: fault[{n}].uav: not a key on a vehicle URL (its faults hit "
                    "this vehicle)"
                )
            table[key] = _option_value(value)
        try:
            specs += _ADAPTER.validate_python([table])
        except ValidationError as exc:
            err = from_validation_error(source, exc, drop=FAULT_KINDS)
            lines = [
                f"{source}: fault[{n}]{i.field.removeprefix('[0]')}: {i.message}"
                for i in err.issues
            ]
            raise ValueError("\n".join(lines)) from None
    return specs
