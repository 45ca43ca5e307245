"""Checking a cluster address before any run goes to it (``rapm sweep --executor dask
--address ...``), with the standard library only.

``distributed.Client(address)`` waits 30 s for a port nobody listens on, and on a port
that answers but is not a Dask scheduler (an SSH or HTTP server) reads the peer's first
bytes as a frame length and allocates it: ``SSH-2.0-`` is 3 EiB. So the address is
probed first: a TCP connection within :data:`TIMEOUT` seconds, and the scheduler's
greeting, which a Dask scheduler sends at once on every new connection (its handshake:
an 8-byte frame length, then the frames), read and checked for a sane length.
"""

from __future__ import annotations

import socket
import struct
from urllib.parse import urlsplit

from ..errors import ParameterError

#: Seconds to wait for the connection and for the scheduler's greeting.
TIMEOUT = 3.0
#: The largest handshake frame a Dask scheduler sends (a few hundred bytes in practice).
MAX_GREETING = 1 << 20


def _host_port(address: str, default_port: int) -> tuple[str, int] | None:
    text = address if "://" in address else f"tcp://{address}"
    try:
        u = urlsplit(text)
        port = u.port
    except ValueError as exc:
        raise ParameterError("--address", address, f"is not host:port ({exc})") from None
    if u.scheme not in ("tcp", "ray"):
        return None  # another transport (tls://, inproc://, ucx://): left to the executor
    if not u.hostname:
        raise ParameterError("--address", address, "has no host (give tcp://HOST:PORT)")
    return u.hostname, port or default_port


def _connect(address: str, host: str, port: int, what: str, timeout: float) -> socket.socket:
    try:
        return socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        raise ParameterError(
            "--address", address, f"is not a reachable {what}: no answer within {timeout:g} s"
        ) from None
    except OSError as exc:
        raise ParameterError(
            "--address", address, f"is not a reachable {what} ({exc.strerror or exc})"
        ) from None


def check_dask_scheduler(address: str, timeout: float = TIMEOUT) -> None:
    """Refuse ``address`` unless a Dask scheduler answers there (see the module)."""
    hp = _host_port(address, 8786)
    if hp is None:
        return
    host, port = hp
    s = _connect(address, host, port, "Dask scheduler", timeout)
    try:
        s.settimeout(timeout)
        head = b""
        try:
            while len(head) < 8:
                chunk = s.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
        except TimeoutError:
            pass
        except OSError as exc:
            raise ParameterError(
                "--address", address, f"is not a Dask scheduler ({exc.strerror or exc})"
            ) from None
    finally:
        s.close()
    if len(head) < 8:
        raise ParameterError(
            "--address",
            address,
            f"answers TCP but is not a Dask scheduler (no greeting within {timeout:g} s)",
        )
    (size,) = struct.unpack("<Q", head)
    if not 0 < size <= MAX_GREETING:
        shown = head.decode("ascii", "replace").strip()
        raise ParameterError(
            "--address",
            address,
            f"answers TCP but is not a Dask scheduler (it greets with {shown!r})",
        )


def check_ray_address(address: str, timeout: float = TIMEOUT) -> None:
    """Refuse a ``host:port`` (or ``ray://host:port``) nobody listens on, quickly."""
    if address == "auto" or ":" not in address:
        return
    hp = _host_port(address, 10001)
    if hp is None:
        return
    _connect(address, *hp, "Ray cluster", timeout).close()


def check_address(executor: str, address) -> None:
    """The check of ``--address`` for ``executor`` (``None``: a local cluster)."""
    if address is None:
        return
    if not isinstance(address, str) or not address.strip():
        raise ParameterError("--address", address, "must be an address, e.g. tcp://host:8786")
    if executor == "dask":
        check_dask_scheduler(address)
    elif executor == "ray":
        check_ray_address(address)
