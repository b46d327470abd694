"""Write the README's screenshots of the operator's views into docs/:

    .venv/bin/python tools/watch_screenshots.py [--scenario scenarios/extra/circle8_v2_r10.toml]

Flies the scenario in real time (``swarm-agent sim --realtime --web``'s observer on the
simulated base station's radio); at ``--at`` seconds after START it saves the live web
page (headless Chromium) and the terminal view of ``base watch`` (rich's SVG export of
the same renderable, rasterised by Chromium); then it flies the scenario again in
virtual time and screenshots its replay.html at ``--replay-at`` seconds
(``replay.html#t=18``). Needs Debian's chromium.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console

from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Keyring
from swarm_agent.experiments.runner import run_scenario
from swarm_agent.radios.base import Radio
from swarm_agent.watch.listen import listen
from swarm_agent.watch.terminal import render
from swarm_agent.watch.view import SwarmView
from swarm_agent.watch.web import LivePage, bound_url

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "watch"))
from cdp_browser import Browser  # noqa: E402  (the tests' DevTools client)


def shoot(chromium: str, url: str, png: Path, width: int, height: int, wait_ms: int) -> None:
    """Open ``url`` in headless Chromium (DevTools protocol), wait, save a PNG."""
    browser = Browser(chromium)
    try:
        page = browser.open(url, width=width, height=height)
        page.wait_for("document.readyState === 'complete'")
        if "replay" in url:
            page.wait_for("window.replayLoaded === true", timeout=60)
        time.sleep(wait_ms / 1000)
        page.screenshot(png)
        browser.drain()
        if page.errors and not url.endswith(".svg"):  # rich's SVG names a web font
            raise RuntimeError(f"{url}: {page.errors}")
    finally:
        browser.close()
    print(f"wrote {png}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", type=Path, default=REPO / "scenarios/extra/circle8_v2_r10.toml")
    ap.add_argument("--at", type=float, default=10.0, help="seconds after START")
    ap.add_argument("--out", type=Path, default=REPO / "docs")
    ap.add_argument("--replay-at", type=float, default=18.0, help="replay frame shown, s")
    args = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("needs chromium (apt-get install chromium)", file=sys.stderr)
        return 2
    sc = load_scenario(args.scenario)
    p = sc.params_for(sc.uavs[0])
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="watch-shots-"))

    async def observer(
        radio: Radio, keyring: Keyring, wall: Callable[[], float], origin: Origin
    ) -> None:
        view = SwarmView(
            origin,
            safety_distance_m=p.safety_distance_m,
            min_flock_distance_m=p.min_flock_distance_m,
            comm_period_s=p.comm_period_s,
            origin_source=f"scenario {sc.name}",
        )
        page = LivePage(lambda: view.snapshot(wall(), trails=True).to_json())
        async with page.serving("127.0.0.1", 0) as server:
            task = asyncio.create_task(listen(radio, keyring, view, wall=wall))
            while not any(r.state == "FLYING" for r in view.snapshot(wall()).rows):  # noqa: ASYNC110
                await asyncio.sleep(0.2)
            await asyncio.sleep(args.at)
            url = bound_url(server)
            await asyncio.to_thread(
                shoot, chromium, url, args.out / "watch_live.png", 1400, 620, 1000
            )
            console = Console(record=True, width=112, file=io.StringIO())
            console.print(render(view.snapshot(wall())))
            svg = tmp / "terminal.svg"
            console.save_svg(str(svg), title="swarm-agent base watch")
            await asyncio.to_thread(
                shoot, chromium, svg.as_uri(), args.out / "watch_terminal.png", 1000, 315, 200
            )
            await task

    run_scenario(sc, 1, tmp / "live", realtime=True, observer=observer)
    # The replay of the same flight in virtual time (a loaded machine cannot slow it).
    run_scenario(sc, 1, tmp / "run", replay=True)
    replay = (tmp / "run" / "replay.html").as_uri() + f"#t={args.replay_at}"
    shoot(chromium, replay, args.out / "replay.png", 1150, 900, 500)
    return 0


if __name__ == "__main__":
    sys.exit(main())
