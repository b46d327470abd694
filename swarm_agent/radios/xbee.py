"""The XBee radio: broadcast frames through an XBee 802.15.4 module in API mode (digi-xbee).

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import AsyncIterator
from typing import Any
from urllib.parse import parse_qsl, unquote, urlsplit

from digi.xbee.devices import Raw802Device
from digi.xbee.exception import TimeoutException, XBeeException
from digi.xbee.models.address import XBee64BitAddress
from digi.xbee.models.atcomm import ATStringCommand
from digi.xbee.models.options import TransmitOptions
from digi.xbee.models.status import TransmitStatus
from digi.xbee.packets.aft import ApiFrameType
from digi.xbee.packets.raw import TX64Packet
from serial import SerialException

from swarm_agent.radios.base import RadioError, RadioStats

#: The URL schemes this driver opens (``open_url``, ``from_url``).
SCHEMES = ("xbee",)

SPEC_MAX_FRAME_BYTES = 100
"""SPEC §6: one message fits the 100-byte payload of one XBee 802.15.4 frame."""

DEFAULT_BAUD = 115200
DEFAULT_TIMEOUT_S = 2.0
RX_QUEUE_FRAMES = 1024

_READER_LOGGER = "digi.xbee.reader"
_HUNG_UP_WARNING = "Serial exception while reading"


class _HungUpPortFilter(logging.Filter):
    """Drops digi-xbee's per-read warning for a hung-up port.

    On a vanished port pyserial reports "readiness to read but returned no data" on every
    read; digi-xbee's reader logs it and retries at once, flooding the log until we notice
    the loss and close the device (within one poll interval).
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(_HUNG_UP_WARNING)


class _BroadcastRaw802Device(Raw802Device):
    """``Raw802Device`` without digi-xbee's node list, which a broadcast radio does not need.

    With it, digi-xbee's reader thread, on each RX 16-bit frame (0x81, the sender has a
    16-bit MY address, 0 by default) from a node whose 64-bit address it does not know,
    asks that node for SH/SL with a remote AT command and waits for the answer, which only
    the blocked reader could read: every such frame stalls reception by the sync timeout
    (digidotcom/xbee-python issues 296 and 298). digi-xbee's own BLE and IP device classes
    switch the node list off the same way.
    """

    def _init_network(self) -> None:
        return None

    def get_network(self) -> None:
        return None


def _install_log_filter() -> None:
    log = logging.getLogger(_READER_LOGGER)
    if not any(isinstance(f, _HungUpPortFilter) for f in log.filters):
        log.addFilter(_HungUpPortFilter())


class XBeeRadio:
    """A broadcast radio on a local XBee 802.15.4 module in API mode (1 or 2)."""

    def __init__(
        self,
        port: str,
        baud: int = DEFAULT_BAUD,
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        poll_interval_s: float = 0.1,
        loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        if not port:
            raise ValueError("XBee serial port must not be empty")
        if baud <= 0:
            raise ValueError(f"XBee baud rate must be positive, got {baud}")
        if timeout_s <= 0:
            raise ValueError(f"XBee timeout_s must be positive, got {timeout_s}")
        if poll_interval_s <= 0:
            raise ValueError(f"XBee poll_interval_s must be positive, got {poll_interval_s}")
        self.port = port
        self.baud = baud
        self.timeout_s = timeout_s
        self.poll_interval_s = poll_interval_s
        self.max_frame_bytes = SPEC_MAX_FRAME_BYTES
        self.module_max_payload: int | None = None
        """The module's NP (maximum payload bytes), read on open."""
        self.stats = RadioStats()
        self.lost_reason: str | None = None
        """Why the radio became unhealthy (port lost), or None."""
        self._loop = loop
        self._device: Any = None
        self._closed = False
        self._stop = threading.Event()
        self._bridge: threading.Thread | None = None
        self._send_lock = asyncio.Lock()
        self._awaited_status: tuple[int, asyncio.Future[Any]] | None = None
        self._queue: asyncio.Queue[bytes | None] = asyncio.Queue(RX_QUEUE_FRAMES)

    def __repr__(self) -> str:
        return f"XBeeRadio({self.port!r}, {self.baud})"

    @property
    def healthy(self) -> bool:
        return self._device is not None and not self._closed and self.lost_reason is None

    async def open(self) -> None:
        if self._closed:
            raise RadioError(f"XBee radio on {self.port} was closed; create a new one")
        if self._device is not None:
            raise RadioError(f"XBee radio on {self.port} is already open")
        loop = self._loop = self._loop or asyncio.get_running_loop()
        _install_log_filter()
        device, np = await loop.run_in_executor(None, self._open_device)
        self._device = device
        device.add_packet_received_callback(self._on_packet)
        self.module_max_payload = np
        self.max_frame_bytes = min(np, SPEC_MAX_FRAME_BYTES)
        self._bridge = threading.Thread(
            target=self._pump, args=(device, loop), name=f"xbee-rx {self.port}", daemon=True
        )
        self._bridge.start()

    def _open_device(self) -> tuple[Any, int]:
        device = _BroadcastRaw802Device(self.port, self.baud)
        device.set_sync_ops_timeout(self.timeout_s)
        try:
            device.open()
            np = int.from_bytes(device.get_parameter(ATStringCommand.NP), "big")
        except (XBeeException, SerialException, OSError) as exc:
            with contextlib.suppress(Exception):
                device.close()
            raise RadioError(
                f"cannot open XBee 802.15.4 module on {self.port} at {self.baud} baud: {exc}"
            ) from exc
        if np <= 0:
            device.close()
            raise RadioError(f"XBee module on {self.port} reports NP = {np} (no payload)")
        return device, np

    async def send(self, frame: bytes) -> None:
        if len(frame) > self.max_frame_bytes:
            raise RadioError(
                f"frame of {len(frame)} bytes exceeds the XBee maximum of "
                f"{self.max_frame_bytes} bytes"
            )
        device, loop = self._device, self._loop
        if device is None or loop is None or self._closed:
            raise RadioError(f"XBee radio on {self.port} is not open")
        if self.lost_reason is not None:
            self.stats.send_failures += 1
            raise RadioError(f"XBee radio on {self.port}: {self.lost_reason}")
        async with self._send_lock:
            frame_id = device.get_next_frame_id()
            status_future: asyncio.Future[Any] = loop.create_future()
            self._awaited_status = (frame_id, status_future)
            packet = TX64Packet(
                frame_id,
                XBee64BitAddress.BROADCAST_ADDRESS,
                TransmitOptions.NONE.value,
                rf_data=bytes(frame),
            )
            try:
                await loop.run_in_executor(None, device.send_packet, packet)
                status = await asyncio.wait_for(status_future, self.timeout_s)
            except TimeoutError as exc:
                self.stats.send_failures += 1
                raise RadioError(
                    f"XBee on {self.port}: no transmit status within {self.timeout_s} s"
                ) from exc
            except (XBeeException, SerialException, OSError) as exc:
                self.stats.send_failures += 1
                raise RadioError(f"XBee broadcast on {self.port} failed: {exc!r}") from exc
            finally:
                self._awaited_status = None
        if status not in (TransmitStatus.SUCCESS, TransmitStatus.SELF_ADDRESSED):
            self.stats.send_failures += 1
            description = getattr(status, "description", status)
            raise RadioError(f"XBee on {self.port}: transmit status {description}")
        self.stats.frames_sent += 1

    async def frames(self) -> AsyncIterator[bytes]:
        while True:
            frame = await self._queue.get()
            if frame is None:
                return
            yield frame

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._awaited_status is not None and not self._awaited_status[1].done():
            self._awaited_status[1].set_exception(RadioError(f"XBee on {self.port} closed"))
        if self._device is not None and self._loop is not None:
            await self._loop.run_in_executor(None, self._close_device)
        self._put(None)

    def _close_device(self) -> None:
        if self._bridge is not None:
            self._bridge.join()
        with contextlib.suppress(Exception):
            self._device.close()

    # --- event-loop side of the bridge ---------------------------------------------------

    def _put(self, item: bytes | None) -> None:
        if self._queue.full():
            self._queue.get_nowait()
            if item is not None:
                self.stats.drop("rx_queue_full")
        self._queue.put_nowait(item)

    def _on_tx_status(self, frame_id: int, status: Any) -> None:
        awaited = self._awaited_status
        if awaited is not None and awaited[0] == frame_id and not awaited[1].done():
            awaited[1].set_result(status)

    def _deliver(self, frame: bytes) -> None:
        if self._closed:
            return
        self.stats.frames_received += 1
        self._put(frame)

    # --- digi-xbee threads ---------------------------------------------------------------

    def _on_packet(self, packet: Any) -> None:
        """digi-xbee callback (its worker pool): pass TX status frames to the loop."""
        if packet.get_frame_type() != ApiFrameType.TX_STATUS or self._loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is waiting
            self._loop.call_soon_threadsafe(
                self._on_tx_status, packet.frame_id, packet.transmit_status
            )

    def _pump(self, device: Any, loop: asyncio.AbstractEventLoop) -> None:
        """Move received frames to the loop in order; notice the port going away."""
        while not self._stop.is_set():
            reason = self._port_problem(device)
            if reason is None:
                try:
                    message = device.read_data(timeout=self.poll_interval_s)
                except TimeoutException:
                    continue
                except XBeeException as exc:
                    reason = f"serial port lost: {exc}"
                else:
                    if message is not None:
                        try:
                            loop.call_soon_threadsafe(self._deliver, bytes(message.data))
                        except RuntimeError:  # the loop is closed: nobody is listening
                            return
                    continue
            if self._stop.is_set():
                return
            self.lost_reason = reason
            # Closing stops digi-xbee's reader, which spins on a hung-up port.
            with contextlib.suppress(Exception):
                device.close()
            return

    @staticmethod
    def _port_problem(device: Any) -> str | None:
        iface = device.comm_iface
        if iface is None or not iface.is_interface_open:
            return "serial port closed (digi-xbee reader stopped)"
        try:
            # An ioctl on the open fd: fails with EIO once the device is gone, which a
            # read does not report (it returns no data, and digi-xbee retries forever).
            iface.in_waiting  # noqa: B018
        except (OSError, SerialException) as exc:
            return f"serial port lost: {exc}"
        return None


def from_url(url: str) -> XBeeRadio:
    """``xbee:///dev/ttyUSB0?baud=115200&timeout=2`` (or ``xbee://COM3``) → ``XBeeRadio``."""
    parts = urlsplit(url)
    if parts.scheme != "xbee":
        raise ValueError(f"not an XBee radio URL (scheme must be 'xbee'): {url!r}")
    if parts.fragment:
        raise ValueError(f"XBee radio URL must not have a fragment: {url!r}")
    if parts.netloc and parts.path:
        raise ValueError(
            f"XBee radio URL {url!r}: the serial port goes in the path, with three slashes "
            f"(xbee:///dev/ttyUSB0), not a host {parts.netloc!r}"
        )
    port = unquote(parts.netloc or parts.path)
    if port in ("", "/"):
        raise ValueError(f"XBee radio URL names no serial port: {url!r}")
    options: dict[str, str] = {}
    for key, value in parse_qsl(parts.query, keep_blank_values=True):
        if key in options:
            raise ValueError(f"XBee radio URL {url!r}: option {key!r} given twice")
        options[key] = value
    unknown = sorted(set(options) - {"baud", "timeout"})
    if unknown:
        raise ValueError(
            f"XBee radio URL {url!r}: unknown option(s) {', '.join(unknown)} (known: baud, timeout)"
        )
    baud = DEFAULT_BAUD
    if "baud" in options:
        try:
            baud = int(options["baud"])
        except ValueError:
            baud = 0
        if baud <= 0:
            raise ValueError(
                f"XBee radio URL {url!r}: baud must be a positive integer, got {options['baud']!r}"
            )
    timeout_s = DEFAULT_TIMEOUT_S
    if "timeout" in options:
        try:
            timeout_s = float(options["timeout"])
        except ValueError:
            timeout_s = 0.0
        if not timeout_s > 0:
            raise ValueError(
                f"XBee radio URL {url!r}: timeout must be a positive number of seconds, "
                f"got {options['timeout']!r}"
            )
    return XBeeRadio(port, baud, timeout_s=timeout_s)


def open_url(url: str, *, node_id: int = 0, mem_media: object = None) -> XBeeRadio:
    """The driver's entry point for ``radios.factory``: ``from_url``."""
    return from_url(url)
