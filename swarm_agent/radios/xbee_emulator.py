"""An emulated set of XBee 3 802.15.4 modules on pseudo-terminals — a test tool, not a radio.

More in docs/modules.md."""

from __future__ import annotations

import argparse
import contextlib
import heapq
import itertools
import os
import queue
import random
import selectors
import signal
import threading
import time
import tty
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import TracebackType

START = 0x7E
ESCAPE = 0x7D
XON = 0x11
XOFF = 0x13
ESCAPED_BYTES = frozenset((START, ESCAPE, XON, XOFF))

# API frame types (XBee 3 802.15.4).
TX_64 = 0x00
TX_16 = 0x01
AT_COMMAND = 0x08
AT_COMMAND_QUEUE = 0x09
TRANSMIT_REQUEST = 0x10
REMOTE_AT_COMMAND = 0x17
RX_64 = 0x80
RX_16 = 0x81
AT_RESPONSE = 0x88
TX_STATUS = 0x89
TRANSMIT_STATUS = 0x8B
REMOTE_AT_RESPONSE = 0x97

# Status codes.
AT_OK = 0x00
AT_INVALID_COMMAND = 0x02
AT_INVALID_PARAMETER = 0x03
REMOTE_NO_RESPONSE = 0x04
TX_SUCCESS = 0x00
TX_NO_ACK = 0x01
TX_CCA_FAILURE = 0x02
TX_PAYLOAD_TOO_LARGE = 0x74

#: Air time of a frame beyond its payload, bytes: PHY preamble, start and length (6),
#: MAC header with short addresses and PAN id (9), FCS (2), the 802.15.4 inter-frame
#: space and a mean CSMA backoff (≈ 14 byte times at 250 kbit/s).
AIR_OVERHEAD_BYTES = 31
#: A transmission that would wait longer than this for a free channel fails its clear
#: channel assessment (802.15.4: at most 4 backoffs of up to 7 × 320 µs each ≈ 9 ms).
MAX_CSMA_WAIT_S = 0.009

BROADCAST_64 = 0x000000000000FFFF
BROADCAST_16 = 0xFFFF
NO_SHORT_ADDRESS = 0xFFFE

MAX_802154_PAYLOAD = 116
RSSI_MINUS_DBM = 40
SERIAL_HIGH = 0x0013A200
# A pty holds about 4 KiB; beyond this a host that does not read loses frames, as on a UART.
MAX_PENDING_BYTES = 8192


def checksum(frame_data: bytes) -> int:
    """The API-frame checksum: 0xFF minus the low byte of the sum of the frame data."""
    return 0xFF - (sum(frame_data) & 0xFF)


def escape(data: bytes) -> bytes:
    """Escape 0x7E, 0x7D, 0x11 and 0x13 as 0x7D followed by the byte XOR 0x20 (API mode 2)."""
    out = bytearray()
    for b in data:
        if b in ESCAPED_BYTES:
            out += bytes((ESCAPE, b ^ 0x20))
        else:
            out.append(b)
    return bytes(out)


def encode_frame(frame_data: bytes, *, escaped: bool) -> bytes:
    """One API frame on the wire: start delimiter, length, frame data, checksum."""
    if not frame_data:
        raise ValueError("API frame data must not be empty")
    if len(frame_data) > 0xFFFF:
        raise ValueError(f"API frame data of {len(frame_data)} bytes exceeds 65535")
    body = len(frame_data).to_bytes(2, "big") + frame_data + bytes((checksum(frame_data),))
    return bytes((START,)) + (escape(body) if escaped else body)


class FrameDecoder:
    """Incremental API-frame parser: ``feed`` bytes, get whole, checksum-valid frame data.

    In escaped mode a start delimiter inside a frame abandons it and starts a new one, as a
    real module resynchronises; in unescaped mode 0x7E is ordinary data inside a frame.
    """

    def __init__(self, *, escaped: bool) -> None:
        self.escaped = escaped
        self.bad_frames = 0
        self._buf = bytearray()
        self._in_frame = False
        self._escape_next = False

    def feed(self, data: bytes) -> list[bytes]:
        out: list[bytes] = []
        for b in data:
            if not self._in_frame:
                if b == START:
                    self._start()
                continue
            if self.escaped:
                if b == START:
                    self.bad_frames += 1
                    self._start()
                    continue
                if self._escape_next:
                    b ^= 0x20
                    self._escape_next = False
                elif b == ESCAPE:
                    self._escape_next = True
                    continue
            self._buf.append(b)
            if len(self._buf) >= 3:
                length = (self._buf[0] << 8) | self._buf[1]
                if len(self._buf) == length + 3:
                    self._in_frame = False
                    frame_data = bytes(self._buf[2:-1])
                    if length and checksum(frame_data) == self._buf[-1]:
                        out.append(frame_data)
                    else:
                        self.bad_frames += 1
        return out

    def _start(self) -> None:
        self._in_frame = True
        self._buf.clear()
        self._escape_next = False


@dataclass
class EmulatorStats:
    """What the emulated air and serial lines did."""

    transmit_requests: int = 0
    delivered: int = 0
    lost: int = 0
    refused_too_large: int = 0
    at_commands: int = 0
    unknown_commands: dict[str, int] = field(default_factory=dict)
    serial_overflows: int = 0
    bad_frames: int = 0
    air_busy: int = 0
    """Transmissions refused (TX status CCA failure) because the channel was full."""


def _u(value: int, n: int) -> bytes:
    return value.to_bytes(n, "big")


class _Module:
    """One emulated module: its pty, its AT parameters, its serial-line codec."""

    def __init__(self, index: int, *, escaped: bool, short_address: bool, encryption: bool) -> None:
        self.index = index
        self.escaped = escaped
        self.master, self.slave = os.openpty()
        # Raw before any host opens it, so nothing is echoed or translated meanwhile;
        # pyserial sets raw mode again when it opens the path.
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.decoder = FrameDecoder(escaped=escaped)
        self.pending = bytearray()
        self.plugged = True
        self.air_until = 0.0  # when this module's last frame on the shared channel ends
        self.sh = SERIAL_HIGH
        self.sl = 0x41A7_0000 + index + 1
        self.params: dict[str, bytes] = {
            "AP": bytes((2 if escaped else 1,)),
            "HV": _u(0x4241, 2),  # 0x42: XBee 3 TH hardware
            "VR": _u(0x2012, 2),  # 0x20xx: 802.15.4 firmware
            "SH": _u(self.sh, 4),
            "SL": _u(self.sl, 4),
            "MY": _u(index + 1 if short_address else NO_SHORT_ADDRESS, 2),
            "NI": f"EMU-{index}".encode(),
            "CE": b"\x00",
            "CH": b"\x0c",
            "ID": _u(0x3332, 2),
            "DH": _u(0, 4),
            "DL": _u(0xFFFF, 4),
            "BD": b"\x07",  # 115200 baud
            "MM": b"\x00",
            "EE": b"\x01" if encryption else b"\x00",
            "RR": b"\x00",
            "AO": b"\x00",
            "AI": b"\x00",
            "PL": b"\x04",
            "NP": b"",  # computed from MY on read
        }

    @property
    def my(self) -> int:
        return int.from_bytes(self.params["MY"], "big")

    @property
    def address64(self) -> int:
        return (self.sh << 32) | self.sl

    @property
    def np(self) -> int:
        """NP per the user guide's maximum-payload rules (NP assumes a long destination)."""
        encrypted = self.params["EE"] != b"\x00"
        long_source = encrypted or self.my >= NO_SHORT_ADDRESS  # encryption promotes it
        app_header = self.params["MM"] in (b"\x00", b"\x03")
        np = MAX_802154_PAYLOAD - 6  # long destination
        np -= 6 if long_source else 0
        np -= 5 if encrypted else 0
        np -= (4 if encrypted else 2) if app_header else 0
        return np

    def queue_frame(self, frame_data: bytes, stats: EmulatorStats) -> None:
        wire = encode_frame(frame_data, escaped=self.escaped)
        if len(self.pending) + len(wire) > MAX_PENDING_BYTES:
            stats.serial_overflows += 1
            return
        self.pending += wire

    def close(self) -> None:
        self.plugged = False
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class XBeeEmulator:
    """``n_modules`` emulated XBee 3 802.15.4 modules sharing one lossy broadcast medium.

    ``escaped`` selects API mode 2 (True) or 1; ``loss`` is the probability that one
    delivery to one receiver is lost, drawn from ``random.Random(seed)``;
    ``short_addresses`` gives module i the 16-bit address i + 1 (receivers get 0x81
    frames), otherwise MY = 0xFFFE (receivers get 0x80 frames with the 64-bit source);
    ``encryption`` sets EE = 1, which lowers NP to 95 bytes (the payload itself is not
    encrypted: every module would share the key anyway). ``air_kbps`` (none: unlimited)
    makes the modules share one channel of that rate: each frame occupies it for its
    payload plus ``AIR_OVERHEAD_BYTES``, frames are sent one after the other, arrive when
    their transmission ends, and one that would wait longer than ``MAX_CSMA_WAIT_S``
    behind its own module's earlier frames fails with a CCA-failure status (contention
    is fair: a flooding module fills its own queue, not everyone's). Every frame a module sends to
    its host leaves ``latency_s`` after its cause, as a real module needs air and
    processing time; with no delay at all, digi-xbee's synchronous requests (AT commands
    on open) sometimes miss their answer and sleep their whole timeout.
    """

    def __init__(
        self,
        n_modules: int,
        escaped: bool = True,
        loss: float = 0.0,
        seed: int = 0,
        *,
        short_addresses: bool = True,
        encryption: bool = False,
        latency_s: float = 0.002,
        air_kbps: float | None = None,
    ) -> None:
        if air_kbps is not None and not air_kbps > 0:
            raise ValueError(f"air_kbps must be > 0, got {air_kbps}")
        if latency_s < 0:
            raise ValueError(f"latency_s must not be negative, got {latency_s}")
        if n_modules < 1:
            raise ValueError(f"n_modules must be at least 1, got {n_modules}")
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"loss must be a probability in [0, 1], got {loss}")
        self.escaped = escaped
        self.loss = loss
        self.latency_s = latency_s
        self.air_kbps = air_kbps
        self._air_free = 0.0
        self._scheduled: list[tuple[float, int, _Module, bytes]] = []
        self._jammed: dict[int, int] = {}
        self._sequence = itertools.count()
        self.stats = EmulatorStats()
        self._rng = random.Random(seed)
        self._modules = [
            _Module(i, escaped=escaped, short_address=short_addresses, encryption=encryption)
            for i in range(n_modules)
        ]
        self._selector = selectors.DefaultSelector()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._commands: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._closed = False

    @property
    def ports(self) -> list[str]:
        """The device paths a host opens, one per module, in module order."""
        return [m.path for m in self._modules]

    @property
    def max_payloads(self) -> list[int]:
        """Each module's NP value."""
        return [m.np for m in self._modules]

    def start(self) -> None:
        if self._closed:
            raise RuntimeError("XBeeEmulator was stopped; create a new one")
        if self._thread is not None:
            return
        self._selector.register(self._wake_r, selectors.EVENT_READ, None)
        for m in self._modules:
            self._selector.register(m.master, selectors.EVENT_READ, m)
        self._thread = threading.Thread(target=self._run, name="xbee-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close every pty (hosts see their ports vanish)."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._stopping = True
            self._wake()
            self._thread.join()
        for m in self._modules:
            m.close()
        self._selector.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def unplug(self, i: int) -> None:
        """Close module ``i``'s pty, as if its USB adapter were pulled; returns once closed."""
        if not 0 <= i < len(self._modules):
            raise IndexError(f"no module {i}; there are {len(self._modules)}")
        m = self._modules[i]
        if self._thread is None or self._closed:
            m.close()
            return
        done = threading.Event()

        def do() -> None:
            if m.plugged:
                self._selector.unregister(m.master)
                m.close()
            done.set()

        self._commands.put(do)
        self._wake()
        done.wait()

    def jam(self, i: int, status: int | None = TX_CCA_FAILURE) -> None:
        """Make module ``i``'s transmissions fail with ``status`` and reach nobody.

        The default status is 0x02, CCA failure (the channel is busy); ``None`` clears it.
        """
        if not 0 <= i < len(self._modules):
            raise IndexError(f"no module {i}; there are {len(self._modules)}")
        if status is None:
            self._jammed.pop(i, None)
        else:
            self._jammed[i] = status

    def __enter__(self) -> XBeeEmulator:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # --- emulator thread ---------------------------------------------------------------

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wake_w, b"\0")

    def _run(self) -> None:
        while not self._stopping:
            timeout = None
            if self._scheduled:
                timeout = max(0.0, self._scheduled[0][0] - time.monotonic())
            for key, events in self._selector.select(timeout):
                m = key.data
                if m is None:
                    with contextlib.suppress(BlockingIOError):
                        os.read(self._wake_r, 4096)
                    continue
                if not m.plugged:
                    continue
                if events & selectors.EVENT_READ:
                    self._read(m)
                if events & selectors.EVENT_WRITE and m.plugged:
                    self._flush(m)
            while True:
                try:
                    command = self._commands.get_nowait()
                except queue.Empty:
                    break
                command()
            now = time.monotonic()
            while self._scheduled and self._scheduled[0][0] <= now:
                _, _, m, frame_data = heapq.heappop(self._scheduled)
                if m.plugged:
                    m.queue_frame(frame_data, self.stats)
            for m in self._modules:
                if m.plugged and m.pending:
                    self._flush(m)

    def _emit(self, m: _Module, frame_data: bytes, air_s: float = 0.0) -> None:
        """Send a frame to module ``m``'s host after the configured latency (and
        ``air_s`` on the air)."""
        if self.latency_s == 0 and air_s == 0:
            m.queue_frame(frame_data, self.stats)
            return
        due = time.monotonic() + self.latency_s + air_s
        heapq.heappush(self._scheduled, (due, next(self._sequence), m, frame_data))

    def _read(self, m: _Module) -> None:
        try:
            data = os.read(m.master, 4096)
        except BlockingIOError:
            return
        except OSError:
            # EIO: no process holds the slave open; we keep it open, so this is transient.
            return
        before = m.decoder.bad_frames
        for frame_data in m.decoder.feed(data):
            self._handle(m, frame_data)
        self.stats.bad_frames += m.decoder.bad_frames - before

    def _flush(self, m: _Module) -> None:
        if m.pending:
            try:
                n = os.write(m.master, m.pending)
            except BlockingIOError:
                n = 0
            except OSError:
                n = len(m.pending)  # the line is gone; nothing will ever read this
            del m.pending[:n]
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if m.pending else 0)
        if self._selector.get_key(m.master).events != events:
            self._selector.modify(m.master, events, m)

    def _handle(self, m: _Module, frame_data: bytes) -> None:
        kind = frame_data[0]
        if kind in (AT_COMMAND, AT_COMMAND_QUEUE) and len(frame_data) >= 4:
            self._at_command(m, frame_data)
        elif kind == REMOTE_AT_COMMAND and len(frame_data) >= 15:
            self._remote_at_command(m, frame_data)
        elif kind == TX_64 and len(frame_data) >= 11:
            dest64 = int.from_bytes(frame_data[2:10], "big")
            self._transmit(m, frame_data[1], frame_data[11:], dest64=dest64, dest16=None)
        elif kind == TX_16 and len(frame_data) >= 5:
            dest16 = int.from_bytes(frame_data[2:4], "big")
            self._transmit(m, frame_data[1], frame_data[5:], dest64=None, dest16=dest16)
        elif kind == TRANSMIT_REQUEST and len(frame_data) >= 14:
            dest64 = int.from_bytes(frame_data[2:10], "big")
            dest16 = int.from_bytes(frame_data[10:12], "big")
            self._transmit(
                m, frame_data[1], frame_data[14:], dest64=dest64, dest16=dest16, extended=True
            )
        else:
            self.stats.bad_frames += 1

    def _at_command(self, m: _Module, frame_data: bytes) -> None:
        self.stats.at_commands += 1
        frame_id, raw_command = frame_data[1], frame_data[2:4]
        status, answer = self._at_answer(m, raw_command, frame_data[4:])
        if frame_id:
            response = bytes((AT_RESPONSE, frame_id)) + raw_command + bytes((status,)) + answer
            self._emit(m, response)

    def _remote_at_command(self, m: _Module, frame_data: bytes) -> None:
        self.stats.at_commands += 1
        frame_id = frame_data[1]
        dest64 = int.from_bytes(frame_data[2:10], "big")
        dest16 = int.from_bytes(frame_data[10:12], "big")
        raw_command = frame_data[13:15]
        target = next(
            (
                o
                for o in self._modules
                if o is not m
                and o.plugged
                and (o.address64 == dest64 or (dest16 < NO_SHORT_ADDRESS and o.my == dest16))
            ),
            None,
        )
        if target is None:
            status, answer, src64, src16 = REMOTE_NO_RESPONSE, b"", dest64, dest16
        else:
            status, answer = self._at_answer(target, raw_command, frame_data[15:])
            src64, src16 = target.address64, target.my
        if frame_id:
            response = bytes((REMOTE_AT_RESPONSE, frame_id)) + _u(src64, 8) + _u(src16, 2)
            response += raw_command + bytes((status,)) + answer
            self._emit(m, response)

    def _at_answer(self, m: _Module, raw_command: bytes, value: bytes) -> tuple[int, bytes]:
        command = raw_command.decode("ascii", errors="replace").upper()
        if command == "NP":
            return (AT_OK, _u(m.np, 2)) if not value else (AT_INVALID_PARAMETER, b"")
        if command in m.params:
            if value:
                m.params[command] = bytes(value)
                return AT_OK, b""
            return AT_OK, m.params[command]
        if command in ("AC", "WR", "FR", "RE") and not value:
            return AT_OK, b""
        self.stats.unknown_commands[command] = self.stats.unknown_commands.get(command, 0) + 1
        return AT_INVALID_COMMAND, b""

    def _transmit(
        self,
        m: _Module,
        frame_id: int,
        payload: bytes,
        *,
        dest64: int | None,
        dest16: int | None,
        extended: bool = False,
    ) -> None:
        self.stats.transmit_requests += 1
        broadcast = dest64 == BROADCAST_64 or dest16 == BROADCAST_16
        short_destination = broadcast or (dest16 is not None and dest16 < NO_SHORT_ADDRESS)
        limit = m.np + (6 if short_destination else 0)
        if len(payload) > limit:
            self.stats.refused_too_large += 1
            self._status(m, frame_id, TX_PAYLOAD_TOO_LARGE, extended)
            return
        if m.index in self._jammed:
            self._status(m, frame_id, self._jammed[m.index], extended)
            return
        air_s = 0.0
        if self.air_kbps is not None:
            now = time.monotonic()
            # CSMA-CA is fair between contenders: after each frame every waiting module
            # backs off at random, so a module that floods the channel loses as many
            # contentions as it wins and its own queue is what fills up. A frame fails
            # its clear-channel assessment when this module's own frames still ahead
            # of it would hold it longer than the backoffs allow; another module's
            # backlog only delays it.
            if m.air_until - now > MAX_CSMA_WAIT_S:
                self.stats.air_busy += 1
                self._status(m, frame_id, TX_CCA_FAILURE, extended)
                return
            start = max(now, self._air_free)
            self._air_free = start + (len(payload) + AIR_OVERHEAD_BYTES) * 8 / (
                self.air_kbps * 1000.0
            )
            m.air_until = self._air_free
            air_s = self._air_free - now
        if broadcast:
            targets: Iterable[_Module] = (o for o in self._modules if o is not m)
        else:
            targets = [
                o
                for o in self._modules
                if o is not m
                and (
                    (dest64 is not None and dest64 != 0xFFFFFFFFFFFFFFFF and o.address64 == dest64)
                    or (dest16 is not None and dest16 < NO_SHORT_ADDRESS and o.my == dest16)
                )
            ]
        if m.my < NO_SHORT_ADDRESS:
            header = bytes((RX_16,)) + _u(m.my, 2)
        else:
            header = bytes((RX_64,)) + _u(m.address64, 8)
        options = 0x02 if broadcast else 0x00  # bit 1: address broadcast
        rx = header + bytes((RSSI_MINUS_DBM, options)) + payload
        reached = False
        for o in targets:
            # Unplugged modules still draw, so the loss pattern depends only on the seed.
            lost = self.loss > 0.0 and self._rng.random() < self.loss
            if not o.plugged:
                continue
            if lost:
                self.stats.lost += 1
                continue
            self.stats.delivered += 1
            self._emit(o, rx, air_s)
            reached = True
        # A broadcast is never acknowledged, so the sender always hears success.
        self._status(m, frame_id, TX_SUCCESS if broadcast or reached else TX_NO_ACK, extended)

    def _status(self, m: _Module, frame_id: int, status: int, extended: bool) -> None:
        if not frame_id:
            return
        if extended:
            frame = bytes((TRANSMIT_STATUS, frame_id)) + _u(NO_SHORT_ADDRESS, 2)
            frame += bytes((0, status, 0))
        else:
            frame = bytes((TX_STATUS, frame_id, status))
        self._emit(m, frame)


def main(argv: list[str] | None = None) -> int:
    """Run emulated modules until SIGINT/SIGTERM, printing their device paths."""
    p = argparse.ArgumentParser(
        prog="python -m swarm_agent.radios.xbee_emulator",
        description="Emulated XBee 3 802.15.4 modules on pseudo-terminals (a test tool).",
    )
    p.add_argument("--modules", type=int, default=2, help="number of modules (default 2)")
    p.add_argument("--api-mode", type=int, choices=(1, 2), default=2, help="AP (default 2)")
    p.add_argument("--loss", type=float, default=0.0, help="per-delivery loss probability")
    p.add_argument("--seed", type=int, default=0, help="seed of the loss draws")
    p.add_argument(
        "--long-addresses",
        action="store_true",
        help="MY = 0xFFFE on every module (receivers get 0x80 frames)",
    )
    p.add_argument(
        "--air-kbps",
        type=float,
        default=None,
        help="share one channel of this rate (802.15.4: 250); default: unlimited",
    )
    args = p.parse_args(argv)
    try:
        emulator = XBeeEmulator(
            args.modules,
            escaped=args.api_mode == 2,
            loss=args.loss,
            seed=args.seed,
            short_addresses=not args.long_addresses,
            air_kbps=args.air_kbps,
        )
    except ValueError as exc:
        p.error(str(exc))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with emulator:
        for i, path in enumerate(emulator.ports):
            print(f"module {i}: xbee://{path}?baud=115200", flush=True)
        stop.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
