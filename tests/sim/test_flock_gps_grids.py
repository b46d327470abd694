"""The grids behind the README's "flock members under 2 m" paragraph load, and fly the
preset-range flocking setups with the GPS model they say."""

from __future__ import annotations

from pathlib import Path

from swarm_agent.experiments.sweep import load_grid

GRIDS = Path(__file__).resolve().parents[2] / "scenarios" / "grids"


def test_ideal_gps_grid_has_every_preset_range_flocking_setup() -> None:
    g = load_grid(GRIDS / "flock_gps_ideal.toml")
    names = {s.name for s in g.setups}
    assert {"fl2_v1_f2.5", "fl2_v2_f5", "fl2_v3_f7.5", "fl3_v1_f2.5", "fl3_v3_f7.5"} <= names
    assert sum(n.startswith("fca-") for n in names) == 9
    assert all(s.overrides == {"world.gps": "ideal"} for s in g.setups)


def test_common_share_grid_flies_the_1_m_s_rows_with_a_shared_error() -> None:
    g = load_grid(GRIDS / "flock_gps_common.toml")
    assert len(g.setups) == 5
    assert all(s.params["max_speed_mps"] == 1.0 for s in g.setups)
    assert all(s.overrides == {"world.gps_common_share": 0.8} for s in g.setups)
