"""A rerun viewer's address, checked before anything runs (without importing rerun), and
whether a viewer answers there."""

from __future__ import annotations

import re
import socket
import ssl
import time
from urllib.parse import urlsplit

_HOST = re.compile(r"^[A-Za-z0-9._\-:]+$")
#: How long ``ftcontrol run`` gives a viewer (``--spawn``, ``--connect``) by default to
#: answer, and then to take the whole recording [s] (``--viewer-timeout``).
VIEWER_TIMEOUT_S = 15.0
#: The client's connection preface of HTTP/2 (RFC 9113 §3.4), then an empty SETTINGS frame:
#: a gRPC server (rerun's viewer) answers it with a SETTINGS frame of its own.
_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_SETTINGS = 4


class ViewerUnreachable(OSError):
    """Nothing answers as a gRPC (HTTP/2) server at a viewer's address in time."""


def viewer_url(address: str) -> str:
    """The gRPC URL of a viewer given as ``host:port`` or as a URL
    (``rerun+http://127.0.0.1:9876/proxy``).

    Raises:
        ValueError: Not an address: no host, no port, a port outside 1–65535, or another
            scheme; the message names the value and the forms allowed.
    """
    text = str(address).strip()
    url = text if "://" in text else f"rerun+http://{text}/proxy"
    forms = "give HOST:PORT (e.g. 127.0.0.1:9876) or rerun+http://HOST:PORT/proxy"
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise ValueError(f"{address!r} is not a viewer address: {forms}") from None
    host = parts.hostname or ""
    if parts.scheme not in ("rerun+http", "rerun+https", "rerun") or not _HOST.match(host):
        raise ValueError(f"{address!r} is not a viewer address: {forms}")
    if port is None or not 1 <= port <= 65535:
        raise ValueError(f"{address!r} has no port in 1–65535: {forms}")
    return url


def check_viewer(address: str, timeout: float = VIEWER_TIMEOUT_S) -> str:
    """Check that a gRPC server (a rerun viewer) answers at ``address`` within ``timeout``
    seconds in all: it accepts a TCP connection (and a TLS handshake for ``rerun+https``)
    and replies to HTTP/2's connection preface with a SETTINGS frame. Nothing is sent to
    the viewer's recordings.

    Returns:
        The gRPC URL (:func:`viewer_url`).

    Raises:
        ValueError: ``address`` is not an address.
        ViewerUnreachable: Nothing listens there, the host is unknown, or the peer does not
            answer as an HTTP/2 server within ``timeout``; the message says which.
    """
    url = viewer_url(address)
    parts = urlsplit(url)
    host, port = parts.hostname or "", int(parts.port or 0)
    deadline = time.monotonic() + timeout
    where = f"{host}:{port}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        raise ViewerUnreachable(
            f"{where} did not accept a connection within {timeout:g} s"
        ) from None
    except socket.gaierror as exc:
        raise ViewerUnreachable(f"{where}: unknown host ({exc.strerror})") from None
    except OSError as exc:
        raise ViewerUnreachable(
            f"nothing listens at {where} ({exc.strerror or exc}): start a viewer there "
            "first (`rerun`)"
        ) from None
    try:
        if parts.scheme == "rerun+https":
            ctx = ssl.create_default_context()
            ctx.set_alpn_protocols(["h2"])
            sock.settimeout(max(deadline - time.monotonic(), 0.01))
            sock = ctx.wrap_socket(sock, server_hostname=host)
        sock.settimeout(max(deadline - time.monotonic(), 0.01))
        sock.sendall(_PREFACE)
        head = b""
        while len(head) < 9:  # a frame's header: length (3), type (1), flags (1), stream (4)
            sock.settimeout(max(deadline - time.monotonic(), 0.01))
            chunk = sock.recv(9 - len(head))
            if not chunk:
                raise ViewerUnreachable(
                    f"{where} closed the connection without answering as a gRPC server "
                    "(not a rerun viewer?)"
                )
            head += chunk
    except ViewerUnreachable:
        raise
    except TimeoutError:
        raise ViewerUnreachable(
            f"{where} accepted the connection but did not answer within {timeout:g} s "
            "(not a rerun viewer, or a busy one?)"
        ) from None
    except ssl.SSLError as exc:
        raise ViewerUnreachable(f"{where}: TLS handshake failed ({exc.reason})") from None
    except OSError as exc:
        raise ViewerUnreachable(f"{where}: {exc.strerror or exc}") from None
    finally:
        sock.close()
    if head[3] != _SETTINGS:
        raise ViewerUnreachable(
            f"{where} answered, but not as a gRPC (HTTP/2) server: not a rerun viewer?"
        )
    return url
