"""A radio from its URL, behind the faults the URL names (``drivers`` opens the radio)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from swarm_agent.radios.base import Radio
from swarm_agent.radios.drivers import check_radio_url, open_plain, split_fault_options

if TYPE_CHECKING:
    from swarm_agent.radios.mem import MemoryMedium

__all__ = ["check_radio_url", "open_radio", "split_fault_options"]


def open_radio(
    url: str, *, node_id: int, mem_media: dict[str, MemoryMedium] | None = None
) -> Radio:
    """The radio ``url`` names (not yet opened), behind the faults its query names, if
    any. Bad URL → ValueError saying what is wrong."""
    inner_url, faults, seed = split_fault_options(url)
    radio = open_plain(inner_url, node_id=node_id, mem_media=mem_media)
    if not faults:
        return radio
    from swarm_agent.experiments.faults import url_fault_radio

    return url_fault_radio(radio, faults, node_id=node_id, seed=seed, source=f"radio URL {url!r}")
