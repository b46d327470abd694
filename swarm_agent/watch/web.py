"""The live web page of ``base watch --web`` and ``sim --realtime --web``: one HTML page
(no external scripts, tiles or fonts: it works in a field without internet) and a
websocket that pushes the view's snapshot twice a second. Served by ``websockets``
from the process's own event loop."""

from __future__ import annotations

import asyncio
import contextlib
import email.utils
import http
import json
from collections.abc import AsyncIterator, Callable
from importlib import resources
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

#: Seconds between two pushes of the snapshot.
PUSH_PERIOD_S = 0.5


def page_html() -> str:
    """The page (``swarm_agent/watch/live.html``)."""
    return resources.files("swarm_agent.watch").joinpath("live.html").read_text("utf-8")


def parse_host_port(text: str, option: str = "--web") -> tuple[str, int]:
    """``HOST:PORT`` (``:PORT`` means 127.0.0.1); ValueError says what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{option} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:8080")
    return host.strip("[]") or "127.0.0.1", int(port)


def _response(status: http.HTTPStatus, body: bytes, content_type: str) -> Response:
    headers = Headers(
        [
            ("Date", email.utils.formatdate(usegmt=True)),
            ("Connection", "close"),
            ("Content-Length", str(len(body))),
            ("Content-Type", content_type),
            ("Cache-Control", "no-store"),
        ]
    )
    return Response(status.value, status.phrase, headers, body)


class LivePage:
    """Serves the page and pushes ``snapshot()`` (a JSON-able dict) to every browser."""

    def __init__(
        self, snapshot: Callable[[], dict[str, Any]], *, period_s: float = PUSH_PERIOD_S
    ) -> None:
        self.snapshot = snapshot
        self.period_s = period_s
        self._page = page_html().encode("utf-8")
        self.clients = 0

    def _process_request(self, conn: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            return None  # the websocket handshake goes on
        if path in ("/", "/index.html"):
            return _response(http.HTTPStatus.OK, self._page, "text/html; charset=utf-8")
        if path == "/state.json":
            body = json.dumps(self.snapshot(), separators=(",", ":")).encode()
            return _response(http.HTTPStatus.OK, body, "application/json")
        return _response(http.HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

    async def _handler(self, conn: ServerConnection) -> None:
        self.clients += 1
        try:
            while True:
                await conn.send(json.dumps(self.snapshot(), separators=(",", ":")))
                await asyncio.sleep(self.period_s)
        except ConnectionClosed:
            pass
        finally:
            self.clients -= 1

    @contextlib.asynccontextmanager
    async def serving(self, host: str, port: int) -> AsyncIterator[Server]:
        """Listen on ``host:port`` (0: any free port) while the block runs."""
        try:
            server = await serve(
                self._handler,
                host,
                port,
                process_request=self._process_request,
                compression=None,
                server_header="swarm-agent",
            )
        except OSError as exc:
            raise ValueError(f"--web {host}:{port}: cannot listen: {exc.strerror}") from None
        try:
            yield server
        finally:
            server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(server.wait_closed(), 2.0)


def bound_url(server: Server) -> str:
    """``http://HOST:PORT/`` of the server's first socket."""
    host, port = server.sockets[0].getsockname()[:2]
    return f"http://{host}:{port}/"
