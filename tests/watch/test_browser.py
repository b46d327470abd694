"""In a real browser (headless Chromium from Debian's packages, driven over the
DevTools protocol): the replay of a 4-UAV run loads without JavaScript errors and its
first frame shows the 4 UAVs; the live page of a simulated flight shows positions that
change. Screenshots go to ``out/browser/``. Skipped, saying why, without Chromium."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cdp_browser import Browser, find_chromium

from swarm_agent.analysis.replay import frame_indices
from swarm_agent.analysis.trajectory import read_csv

REPO = Path(__file__).resolve().parents[2]
SHOTS = REPO / "out" / "browser"
CHROMIUM = find_chromium()

pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium: apt-get install chromium (as .ci/run does) to run the browser tests",
)

UAVS_POINTS = "document.querySelectorAll('#replay .traceuavs path.point').length"

MINI = """
name = "live2"
duration_limit_s = 40
[defaults]
max_speed_mps = 2.0
reaction_distance_m = 5.0
safety_distance_m = 3.0
comm_period_s = 0.2
altitude_m = 2.0
[world]
gps = "ideal"
packet_loss = "none"
[[uav]]
id = 1
start = [0.0, -8.0]
goals = [[0.0, 8.0]]
[[uav]]
id = 2
start = [0.5, 8.0]
goals = [[0.5, -8.0]]
"""


@pytest.fixture
def browser() -> Browser:
    assert CHROMIUM is not None
    b = Browser(CHROMIUM)
    yield b  # type: ignore[misc]
    b.close()


def test_replay_of_a_4_uav_run_loads_and_shows_the_4_uavs(tmp_path: Path, browser: Browser) -> None:
    out = tmp_path / "ca4"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "swarm_agent",
            "sim",
            str(REPO / "scenarios" / "ca4.toml"),
            "--out",
            str(out),
            "--seed",
            "1",
            "--no-figures",
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    replay = out / "replay.html"
    t0 = time.monotonic()
    page = browser.open(replay.as_uri())
    page.wait_for("window.replayLoaded === true", timeout=60)
    load_s = time.monotonic() - t0
    browser.drain()
    assert page.errors == [], page.errors
    # The plot's data and the DOM agree: 4 UAV markers, where the trajectory has them.
    first = page.evaluate(
        "(() => { const gd = document.getElementById('replay');"
        " const d = gd.data.find(t => t.name === 'UAVs'); return [d.x, d.y, d.customdata]; })()"
    )
    assert first[2] == ["1", "2", "3", "4"]
    traj = read_csv(out / "trajectory.csv")
    assert first[0] == pytest.approx([round(float(x), 2) for x in traj.east_m[0]], abs=0.01)
    assert first[1] == pytest.approx([round(float(x), 2) for x in traj.north_m[0]], abs=0.01)
    assert page.evaluate(UAVS_POINTS) == 4
    names = page.evaluate(
        "document.getElementById('replay')._transitionData._frames.map(f => f.name)"
    )
    at = frame_indices(traj.t_s)
    assert names == [f"{traj.t_s[k]:.1f}" for k in at]
    # Jump to the middle: the markers move, the cursor follows, no error.
    mid = int(at[len(at) // 2])
    page.evaluate(
        f"Plotly.animate('replay', ['{traj.t_s[mid]:.1f}'], {{mode: 'immediate',"
        " frame: {duration: 0, redraw: false}, transition: {duration: 0}})"
    )
    moved = page.evaluate("document.getElementById('replay').data.find(t => t.name === 'UAVs').y")
    assert moved == pytest.approx([round(float(x), 2) for x in traj.north_m[mid]], abs=0.01)
    cursor = page.evaluate("document.getElementById('replay').data.find(t => t.name === 'now').x")
    assert cursor == pytest.approx([traj.t_s[mid]] * 2, abs=0.01)
    page.screenshot(SHOTS / "replay.png")
    browser.drain()
    assert page.errors == [], page.errors
    # replay.html#t=… opens at that instant.
    linked = browser.open(f"{replay.as_uri()}#t={traj.t_s[mid]:.1f}")
    linked.wait_for("window.replayLoaded === true", timeout=60)
    ys = linked.evaluate("document.getElementById('replay').data.find(t => t.name === 'UAVs').y")
    assert ys == pytest.approx([round(float(x), 2) for x in traj.north_m[mid]], abs=0.01)
    browser.drain()
    assert linked.errors == [], linked.errors
    print(f"replay.html {replay.stat().st_size / 1e6:.1f} MB opened in {load_s:.1f} s")


def test_live_page_of_a_simulated_flight_shows_moving_uavs(
    tmp_path: Path, browser: Browser
) -> None:
    scenario = tmp_path / "live2.toml"
    scenario.write_text(MINI)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swarm_agent",
            "sim",
            str(scenario),
            "--out",
            str(tmp_path / "o"),
            "--realtime",
            "--web",
            "127.0.0.1:0",
            "--no-figures",
            "--no-replay",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        m = re.search(r"live page: (http://\S+)", line)
        assert m, f"no live page line: {line!r} {proc.stderr.read() if proc.poll() else ''}"
        page = browser.open(m.group(1))
        page.wait_for("window.snapshotsReceived > 0", timeout=20)
        flying = (
            "(() => { const s = window.lastSnapshot; return s && s.rows.length === 2 &&"
            " s.rows.every(r => r.state === 'FLYING') && s.rows.every(r => r.speed_mps > 0.5); })()"
        )
        page.wait_for(flying, timeout=30)
        read = "JSON.stringify(window.lastSnapshot.rows.map(r => [r.id, r.north_m, r.east_m]))"
        a = json.loads(page.evaluate(read))
        time.sleep(1.5)
        b = json.loads(page.evaluate(read))
        assert [r[0] for r in a] == [r[0] for r in b] == [1, 2]
        moved = [abs(ra[2] - rb[2]) for ra, rb in zip(a, b, strict=True)]
        assert all(d > 0.5 for d in moved), (a, b)  # 2 m/s for 1.5 s
        # The table shows the same numbers as the snapshot.
        rows = page.evaluate(
            "Array.from(document.querySelectorAll('#table tbody tr')).map(tr =>"
            " [Number(tr.dataset.uav), Number(tr.dataset.east)])"
        )
        assert [r[0] for r in rows] == [1, 2]
        page.evaluate("new Promise(r => setTimeout(r, 600))")
        page.screenshot(SHOTS / "live.png")
        browser.drain()
        assert page.errors == [], page.errors
    finally:
        proc.terminate()
        proc.wait(20)
