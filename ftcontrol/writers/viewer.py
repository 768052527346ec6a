"""A rerun viewer's address, checked before anything runs (without importing rerun)."""

from __future__ import annotations

import re
from urllib.parse import urlsplit

_HOST = re.compile(r"^[A-Za-z0-9._\-:]+$")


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
