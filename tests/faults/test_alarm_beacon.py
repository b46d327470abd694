"""After an ALARM a UAV that may still be airborne keeps broadcasting its last known
position, so that the others can still avoid it (a lost flight-controller link with an
autopilot failsafe that *holds* used to leave it hovering, silent, in their way)."""

from __future__ import annotations

import pytest
from fault_scenarios import ca2, fly

HOLD = '[[fault]]\nkind = "link_drop"\nuav = 1\nat_s = 5.0\nfailsafe = "hold"\n'


@pytest.mark.parametrize("seed", [0, 1])
def test_a_uav_hovering_after_a_lost_link_stays_visible_and_is_avoided(seed: int) -> None:
    m = fly(ca2(HOLD), seed)
    assert "1" in m["alarms"] and "link" in m["alarms"]["1"]
    assert "2" not in m["alarms"]
    uav2 = next(u for u in m["uavs"] if u["id"] == 2)
    assert uav2["reached_goal"]
    # Counted over every instant both are airborne, the hovering UAV included.
    assert m["faults"]["airborne"]["safety_violations"] == 0
    assert m["faults"]["airborne"]["min_distance_m"] > 5.0
