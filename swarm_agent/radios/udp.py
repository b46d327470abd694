"""UDP radios for Wi-Fi and SITL: IPv4 broadcast and multicast on asyncio datagram endpoints.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import errno
import ipaddress
import socket
import struct
import sys
from collections.abc import AsyncIterator
from urllib.parse import urlsplit

from swarm_agent.radios.base import FrameFilter, RadioError, RadioStats, frames_until_closed
from swarm_agent.radios.url import host_port, integer, query

#: The URL schemes this driver opens (``open_url``).
SCHEMES = ("udp-broadcast", "udp-multicast")
DEFAULT_BROADCAST_ADDR = "255.255.255.255"
DEFAULT_MTU = 100
"""Same as an XBee 802.15.4 payload, so a fleet on UDP behaves as on XBee."""
MAX_MTU = 1472
"""Largest UDP payload in one unfragmented 1500-byte Ethernet frame."""
DEFAULT_QUEUE_FRAMES = 256
#: Datagrams read per wake-up of the event loop before other callbacks get their turn.
DRAIN_BATCH = 64
#: At most this many datagrams are read per second (in slices of ``BUDGET_SLICE_S``);
#: beyond it the radio stops reading until the slice ends, and the kernel keeps what
#: its buffer holds and drops the rest (``stats.kernel_dropped``). A fleet sends a few
#: hundred frames a second; the budget only bites on a flood of frame-shaped junk that
#: passes the frame filter, and keeps the agent from spending its core on it.
READ_BUDGET_PER_S = 10_000
BUDGET_SLICE_S = 0.02
#: Receive buffer asked for (Linux caps it at ``net.core.rmem_max`` unless the process may
#: force it); the default (≈ 200 kB) holds ≈ 0.2 s of a 1 MB/s flood.
RCVBUF_BYTES = 4 * 1024 * 1024

# Linux socket options Python's socket module does not name (asm-generic values; x86,
# arm and arm64 share them).
_SO_ATTACH_FILTER = 26
_SO_RCVBUFFORCE = 33
_SO_RXQ_OVFL = 40
_ON_LINUX = sys.platform.startswith("linux")
_UDP_HEADER = 8
_ANC_BYTES = socket.CMSG_SPACE(4)
_FATAL_ERRNOS = frozenset({errno.EBADF, errno.ENOTSOCK, errno.EINVAL})


def _ipv4(what: str, addr: str) -> str:
    try:
        return str(ipaddress.IPv4Address(addr))
    except ValueError:
        raise ValueError(f"{what} must be an IPv4 address, got {addr!r}") from None


def _check_port(port: int) -> int:
    if not 1 <= port <= 65535:
        raise ValueError(f"UDP port must be 1–65535, got {port}")
    return port


def bpf_program(flt: FrameFilter) -> list[tuple[int, int, int, int]]:
    """Classic BPF instructions ``(code, jt, jf, k)`` accepting the UDP datagrams whose
    payload has one of ``flt.lengths`` and starts with ``flt.prefix``. A socket filter on
    a UDP socket sees the packet from the UDP header on (8 bytes before the payload)."""
    ldb, ld_len, jeq, ret = 0x30, 0x80, 0x15, 0x06
    lengths = sorted(flt.lengths)
    first_prefix = 1 + len(lengths)
    accept = first_prefix + 2 * len(flt.prefix)
    drop = accept + 1
    # Jump offsets count from the next instruction.
    prog: list[tuple[int, int, int, int]] = [(ld_len, 0, 0, 0)]
    for i, n in enumerate(lengths):
        at = 1 + i
        on_miss = drop - (at + 1) if i == len(lengths) - 1 else 0
        prog.append((jeq, first_prefix - (at + 1), on_miss, _UDP_HEADER + n))
    for j, byte in enumerate(flt.prefix):
        at = first_prefix + 2 * j + 1
        prog.append((ldb, 0, 0, _UDP_HEADER + j))
        prog.append((jeq, 0, drop - (at + 1), byte))
    prog.append((ret, 0, 0, 0xFFFF))  # accept (up to 64 KiB)
    prog.append((ret, 0, 0, 0))  # drop
    return prog


def attach_frame_filter(sock: socket.socket, flt: FrameFilter) -> bool:
    """Attach ``flt`` to ``sock`` as a kernel socket filter; False where it cannot be."""
    if not _ON_LINUX:
        return False
    prog = bpf_program(flt)
    code = ctypes.create_string_buffer(b"".join(struct.pack("HBBI", *ins) for ins in prog))
    fprog = struct.pack("HP", len(prog), ctypes.addressof(code))
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_ATTACH_FILTER, fprog)
    except OSError:
        return False
    return True


def enlarge_receive_buffer(sock: socket.socket, nbytes: int = RCVBUF_BYTES) -> int:
    """Ask for a receive buffer of ``nbytes`` (forced where the process may); the size
    the kernel granted (Linux reports twice the payload it accounts for)."""
    for opt in ((_SO_RCVBUFFORCE,) if _ON_LINUX else ()) + (socket.SO_RCVBUF,):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, nbytes)
            break
        except OSError:
            continue
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


class _UdpRadio:
    """Shared machinery; subclasses set up the two sockets."""

    def __init__(self, addr: str, port: int, *, iface: str | None, mtu: int) -> None:
        if not 1 <= mtu <= MAX_MTU:
            raise ValueError(f"mtu must be 1–{MAX_MTU} bytes, got {mtu}")
        self.addr = addr
        self.port = _check_port(port)
        self.iface = _ipv4("iface", iface) if iface is not None else None
        self.max_frame_bytes = mtu
        self.stats = RadioStats()
        self.own_source: tuple[str, int] | None = None
        """(address, port) our frames come from; datagrams from there are dropped."""
        self._queue: asyncio.Queue[bytes | None] = asyncio.Queue()
        self._recv_sock: socket.socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._send_sock: socket.socket | None = None
        self.frame_filter: FrameFilter | None = None
        """Set before ``open()``: datagrams that cannot be fleet frames are dropped early."""
        self.kernel_filter = False
        """Whether ``frame_filter`` runs in the kernel (else it is checked here)."""
        self.rcvbuf_bytes = 0
        """The receive buffer the kernel granted."""
        self.read_budget_per_s = READ_BUDGET_PER_S
        self._slice_end = 0.0
        self._slice_left = 0
        self._resume_handle: asyncio.TimerHandle | None = None
        self._closed = False
        self._lost = False

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.addr}:{self.port})"

    @property
    def healthy(self) -> bool:
        return self._recv_sock is not None and not self._closed and not self._lost

    def _recv_socket(self) -> socket.socket:
        raise NotImplementedError

    def _configure_send(self, sock: socket.socket) -> None:
        raise NotImplementedError

    async def open(self) -> None:
        if self._closed:
            raise RadioError(f"{self!r} is closed; create a new one")
        if self._recv_sock is not None:
            return
        loop = asyncio.get_running_loop()
        recv = send = None
        try:
            recv = self._recv_socket()
            recv.setblocking(False)
            self.rcvbuf_bytes = enlarge_receive_buffer(recv)
            if _ON_LINUX:
                recv.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self.stats.kernel_dropped = 0
            if self.frame_filter is not None:
                self.kernel_filter = attach_frame_filter(recv, self.frame_filter)
            send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._configure_send(send)
            send.bind((self.iface or "", 0))
            send.connect((self.addr, self.port))
            send.setblocking(False)
            host, port = send.getsockname()[:2]
            self.own_source = (str(host), int(port))
            loop.add_reader(recv.fileno(), self._drain)
        except OSError as exc:
            for s in (recv, send):
                if s is not None:
                    s.close()
            raise RadioError(
                f"cannot open {self!r}: {exc.strerror or exc}{self._hint(exc)}"
            ) from exc
        self._send_sock = send
        self._recv_sock = recv
        self._loop = loop

    def _hint(self, exc: OSError) -> str:
        return ""

    async def send(self, frame: bytes) -> None:
        if self._send_sock is None or not self.healthy:
            self.stats.send_failures += 1
            raise RadioError(f"{self!r} is not open")
        if len(frame) > self.max_frame_bytes:
            self.stats.send_failures += 1
            raise RadioError(f"frame of {len(frame)} bytes exceeds mtu {self.max_frame_bytes}")
        try:
            self._send_sock.send(frame)
        except OSError as exc:  # includes a full send buffer (BlockingIOError)
            self.stats.send_failures += 1
            raise RadioError(f"{self!r}: send failed: {exc.strerror or exc}") from exc
        self.stats.frames_sent += 1

    def _drain(self) -> None:
        """The socket is readable: read up to ``DRAIN_BATCH`` datagrams, then let the loop
        run its other callbacks (it calls us again while data waits)."""
        sock, loop = self._recv_sock, self._loop
        if sock is None or loop is None:
            return
        now = loop.time()
        if now >= self._slice_end:
            self._slice_end = now + BUDGET_SLICE_S
            self._slice_left = max(1, round(self.read_budget_per_s * BUDGET_SLICE_S))
        bufsize = self.max_frame_bytes + 1  # one more: a longer datagram shows as oversize
        for _ in range(min(DRAIN_BATCH, self._slice_left)):
            self._slice_left -= 1
            try:
                data, anc, _flags, addr = sock.recvmsg(bufsize, _ANC_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _FATAL_ERRNOS:
                    self._on_lost(exc)
                    return
                self.stats.drop("socket_error")
                continue
            for level, kind, value in anc:
                if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                    self.stats.kernel_dropped = int.from_bytes(value[:4], sys.byteorder)
            self._on_datagram(data, (str(addr[0]), int(addr[1])))
        if self._slice_left <= 0 and self._resume_handle is None:
            # Over budget: stop reading (no wake-ups either) until the slice ends.
            self.stats.drop("throttled_slices")
            loop.remove_reader(sock.fileno())
            self._resume_handle = loop.call_at(self._slice_end, self._resume)

    def _resume(self) -> None:
        self._resume_handle = None
        if self._loop is not None and self._recv_sock is not None and not self._closed:
            self._loop.add_reader(self._recv_sock.fileno(), self._drain)

    def _on_datagram(self, data: bytes, source: tuple[str, int]) -> None:
        if source == self.own_source:
            self.stats.drop("own")
            return
        if len(data) > self.max_frame_bytes:
            self.stats.drop("oversize")
            return
        flt = self.frame_filter
        if flt is not None and not flt.passes(data):
            self.stats.drop("filtered")
            return
        if self._queue.qsize() >= DEFAULT_QUEUE_FRAMES:
            self.stats.drop("overflow")
            return
        self.stats.frames_received += 1
        self._queue.put_nowait(data)

    def _on_lost(self, exc: Exception | None) -> None:
        if not self._closed:
            self._lost = True
        self._stop_reading()
        self._queue.put_nowait(None)

    def _stop_reading(self) -> None:
        if self._resume_handle is not None:
            self._resume_handle.cancel()
            self._resume_handle = None
        if self._loop is not None and self._recv_sock is not None:
            with contextlib.suppress(Exception):
                self._loop.remove_reader(self._recv_sock.fileno())
            self._loop = None

    def frames(self) -> AsyncIterator[bytes]:
        """Received frames (not our own) until ``close()`` or the socket is lost."""
        return frames_until_closed(self._queue)

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop_reading()
        if self._recv_sock is not None:
            self._recv_sock.close()
        if self._send_sock is not None:
            self._send_sock.close()
        self._queue.put_nowait(None)


def _reusable_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if hasattr(socket, "SO_REUSEPORT"):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    return s


class UdpBroadcastRadio(_UdpRadio):
    """``udp-broadcast://[ADDR]:PORT[?iface=LOCAL_ADDR&mtu=N]``; ADDR defaults to
    255.255.255.255; ``iface`` binds the send socket to a local address."""

    def __init__(
        self,
        port: int,
        addr: str = DEFAULT_BROADCAST_ADDR,
        *,
        iface: str | None = None,
        mtu: int = DEFAULT_MTU,
    ) -> None:
        super().__init__(_ipv4("broadcast address", addr), port, iface=iface, mtu=mtu)

    def _recv_socket(self) -> socket.socket:
        s = _reusable_socket()
        try:
            s.bind(("", self.port))
        except OSError:
            s.close()
            raise
        return s

    def _configure_send(self, sock: socket.socket) -> None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)

    def _hint(self, exc: OSError) -> str:
        return (
            " (no route for the broadcast: on one machine use udp-broadcast://127.255.255.255:"
            f"{self.port})"
            if self.addr == DEFAULT_BROADCAST_ADDR
            else ""
        )


class UdpMulticastRadio(_UdpRadio):
    """``udp-multicast://GROUP:PORT[?ttl=1&iface=ADDR&mtu=N]``: joins GROUP on the
    interface with address ``iface`` (default: the kernel's choice) and hears its own
    host's other agents (IP_MULTICAST_LOOP on)."""

    def __init__(
        self,
        group: str,
        port: int,
        *,
        ttl: int = 1,
        iface: str | None = None,
        mtu: int = DEFAULT_MTU,
    ) -> None:
        g = _ipv4("multicast group", group)
        if not ipaddress.IPv4Address(g).is_multicast:
            raise ValueError(f"multicast group must be in 224.0.0.0/4, got {group}")
        if not 0 <= ttl <= 255:
            raise ValueError(f"ttl must be 0–255, got {ttl}")
        super().__init__(g, port, iface=iface, mtu=mtu)
        self.ttl = ttl

    def _recv_socket(self) -> socket.socket:
        s = _reusable_socket()
        try:
            try:
                # Binding to the group (Linux) keeps out other traffic to the port.
                s.bind((self.addr, self.port))
            except OSError:
                s.bind(("", self.port))
            mreq = socket.inet_aton(self.addr) + socket.inet_aton(self.iface or "0.0.0.0")
            s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        except OSError:
            s.close()
            raise
        return s

    def _configure_send(self, sock: socket.socket) -> None:
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, self.ttl)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        if self.iface is not None:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(self.iface))

    def _hint(self, exc: OSError) -> str:
        return "" if self.iface else " (on one machine add ?iface=127.0.0.1)"


def open_url(url: str, *, node_id: int = 0, mem_media: object = None) -> _UdpRadio:
    """``udp-broadcast://[ADDR]:PORT[?iface=LOCAL&mtu=N]`` (ADDR defaults to
    255.255.255.255) or ``udp-multicast://GROUP:PORT[?ttl=1&iface=ADDR&mtu=N]``."""
    parts = urlsplit(url)
    scheme = parts.scheme
    if scheme == "udp-broadcast":
        q = query(url, parts, ("iface", "mtu"))
        addr, port = host_port(url, parts, DEFAULT_BROADCAST_ADDR)
        return UdpBroadcastRadio(
            port,
            addr,
            iface=q.get("iface"),
            mtu=integer(url, "mtu", q.get("mtu", str(DEFAULT_MTU))),
        )
    if scheme == "udp-multicast":
        q = query(url, parts, ("ttl", "iface", "mtu"))
        group, port = host_port(url, parts, None)
        return UdpMulticastRadio(
            group,
            port,
            ttl=integer(url, "ttl", q.get("ttl", "1")),
            iface=q.get("iface"),
            mtu=integer(url, "mtu", q.get("mtu", str(DEFAULT_MTU))),
        )
    raise ValueError(f"radio URL {url!r}: not a UDP radio URL (schemes: {', '.join(SCHEMES)})")
