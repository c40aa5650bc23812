"""MAVLink 2 over loopback sockets, without pymavlink's global dialect switching.

``pymavlink.mavutil`` connections switch the *process-wide* dialect and set
``MAVLINK20`` in ``os.environ`` when they first see a MAVLink 2 frame, which would change
how every other module in the process (and every test) encodes messages. So this module
owns its sockets and uses only pymavlink's generated MAVLink 2 codec, one instance per
endpoint. The same :class:`Endpoint` serves the vehicle and the tests' ground station.
"""

from __future__ import annotations

import ipaddress
import selectors
import socket
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.config import SimulatorError

MAV = mavlink2
SCHEMES = ("udpout", "udpin", "tcpin", "tcp")
UDP_MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class LinkAddress:
    """A parsed MAVLink URL: ``scheme:host:port`` (``udpin://host:port`` also accepted)."""

    scheme: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


def parse_url(url: str) -> LinkAddress:
    """Parse ``udpout:HOST:PORT``, ``udpin:``, ``tcpin:`` or ``tcp:`` (``udp:`` = ``udpin:``)."""
    scheme, sep, rest = url.partition(":")
    scheme = "udpin" if scheme == "udp" else scheme
    rest = rest.removeprefix("//")
    host, sep2, port_text = rest.rpartition(":")
    if not sep or not sep2 or scheme not in SCHEMES or not host:
        raise SimulatorError(
            f"MAVLink URL {url!r} is not one of {', '.join(s + ':HOST:PORT' for s in SCHEMES)}"
        )
    try:
        port = int(port_text)
    except ValueError:
        raise SimulatorError(f"MAVLink URL {url!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise SimulatorError(f"MAVLink URL {url!r}: port {port} is out of range")
    return LinkAddress(scheme, host.strip("[]"), port)


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and 127.0.0.0/8 / ::1 literals (names are never resolved)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def checked_address(url: str, allow_remote: bool) -> LinkAddress:
    """Parse ``url`` and refuse a non-loopback host unless ``allow_remote``."""
    address = parse_url(url)
    if not allow_remote and not is_loopback(address.host):
        raise SimulatorError(
            f"refusing MAVLink address {address.host!r} in {url!r}: the mock vehicle only "
            "binds/sends to loopback (127.0.0.0/8, localhost) unless --allow-remote is given"
        )
    return address


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that was free a moment ago (bind port 0 and read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def _resolve(host: str) -> str:
    """``localhost`` becomes 127.0.0.1 so UDP replies can be matched to the peer."""
    return "127.0.0.1" if host.lower() == "localhost" else host


class Endpoint:
    """One MAVLink 2 link end: send messages, poll for received ones.

    * ``udpout``: sends to host:port from an ephemeral port and accepts replies from anyone
      (the way PX4 SITL talks to a ground station listening on 14540).
    * ``udpin``: binds host:port and replies to whoever sent last.
    * ``tcpin``: listens on host:port and serves one client at a time.
    * ``tcp``: connects to host:port.
    """

    def __init__(self, address: LinkAddress, source_system: int, source_component: int) -> None:
        self.address = address
        self._codec = MAV.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._codec.robust_parsing = True
        self._selector = selectors.DefaultSelector()
        self._listener: socket.socket | None = None
        self._sock: socket.socket | None = None
        self._peer: tuple[str, int] | None = None
        try:
            self._open()
        except OSError as exc:
            self.close()
            raise SimulatorError(f"cannot open MAVLink link {address}: {exc.strerror}") from None

    @property
    def source_system(self) -> int:
        """The system id this endpoint's messages carry."""
        return int(self._codec.srcSystem)

    @property
    def source_component(self) -> int:
        """The component id this endpoint's messages carry."""
        return int(self._codec.srcComponent)

    def _open(self) -> None:
        host, port = _resolve(self.address.host), self.address.port
        scheme = self.address.scheme
        if scheme == "udpout":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._peer = (host, port)
        elif scheme == "udpin":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((host, port))
        elif scheme == "tcpin":
            self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((host, port))
            self._listener.listen(1)
            self._listener.setblocking(False)
            self._selector.register(self._listener, selectors.EVENT_READ)
            return
        else:
            self._sock = socket.create_connection((host, port), timeout=2.0)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.setblocking(False)
        self._selector.register(self._sock, selectors.EVENT_READ)

    @property
    def bound_port(self) -> int:
        """The local port (useful after binding port 0)."""
        sock = self._listener or self._sock
        return int(sock.getsockname()[1]) if sock is not None else 0

    def pack(self, msg: Any) -> bytes:
        """Encode ``msg`` as one MAVLink 2 frame with this endpoint's ids and next sequence."""
        frame = bytes(msg.pack(self._codec))
        self._codec.seq = (self._codec.seq + 1) % 256
        return frame

    def send(self, msg: Any) -> None:
        """Encode and send ``msg``."""
        self.send_frame(self.pack(msg))

    def send_frame(self, frame: bytes) -> None:
        """Send an already encoded frame; silently dropped while no peer is known."""
        try:
            if self._sock is None:
                return
            if self.address.scheme in ("udpout", "udpin"):
                if self._peer is not None:
                    self._sock.sendto(frame, self._peer)
            else:
                self._sock.sendall(frame)
        except (BlockingIOError, ConnectionRefusedError):
            return
        except OSError:
            self._drop_client()

    def poll(self, timeout: float) -> list[Any]:
        """Wait up to ``timeout`` s for data; return the messages decoded (maybe none)."""
        messages: list[Any] = []
        for key, _events in self._selector.select(timeout):
            if key.fileobj is self._listener:
                self._accept()
            else:
                messages.extend(self._read())
        return messages

    def recv_match(
        self, types: str | tuple[str, ...], timeout: float, condition: Any = None
    ) -> Any | None:
        """The next message of one of ``types`` (and passing ``condition``) within ``timeout``."""
        wanted = (types,) if isinstance(types, str) else types
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            for msg in self.poll(min(remaining, 0.05)):
                if msg.get_type() in wanted and (condition is None or condition(msg)):
                    return msg
        return None

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            client, _addr = self._listener.accept()
        except BlockingIOError:
            return
        self._drop_client()
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = client
        self._selector.register(client, selectors.EVENT_READ)

    def _drop_client(self) -> None:
        """Forget a TCP client that went away (the listener keeps accepting)."""
        if self._sock is not None and self.address.scheme == "tcpin":
            self._selector.unregister(self._sock)
            self._sock.close()
            self._sock = None
            self._codec.buf = bytearray()
            self._codec.buf_index = 0

    def _read(self) -> list[Any]:
        if self._sock is None:
            return []
        try:
            if self.address.scheme in ("udpout", "udpin"):
                data, sender = self._sock.recvfrom(UDP_MAX_DATAGRAM)
                if self.address.scheme == "udpin":
                    self._peer = sender
            else:
                data = self._sock.recv(UDP_MAX_DATAGRAM)
                if not data:
                    self._drop_client()
                    return []
        except (BlockingIOError, ConnectionRefusedError):
            return []
        except OSError:
            self._drop_client()
            return []
        decoded = self._codec.parse_buffer(data) or []
        return [m for m in decoded if m.get_type() != "BAD_DATA"]

    def close(self) -> None:
        """Close the sockets."""
        for sock in (self._sock, self._listener):
            if sock is not None:
                sock.close()
        self._sock = None
        self._listener = None
        self._selector.close()


def open_endpoint(
    url: str, source_system: int = 255, source_component: int = 190, allow_remote: bool = False
) -> Endpoint:
    """Open a MAVLink 2 endpoint (what a test's ground station uses to talk to the vehicle)."""
    return Endpoint(checked_address(url, allow_remote), source_system, source_component)
