"""Who may use the web page's server: the token, Host and Origin policy of every request.

* **Host**: a request whose ``Host`` is neither an address nor one of this host's names
  (:func:`host_names`) is refused (``bad_host``, 403): a page of another site that re-points its
  own name at this address (DNS rebinding) cannot read the page or open the WebSocket.
* **Origin**: a WebSocket whose ``Origin`` is not this server is refused (``bad_origin``, 403).
* **Token** (``--web-token``; '' = none): the page, its JSON, the model and the WebSocket need it,
  as ``?token=`` (the page then sets an HttpOnly, SameSite=Strict cookie, :meth:`Access.cookie`,
  so its own requests carry it), an ``Authorization: Bearer`` header or that cookie (``token``,
  401); the page's code and three.js (:data:`PUBLIC`) are not secret.
"""
from __future__ import annotations

import hmac
import ipaddress
import re
import socket
from urllib.parse import parse_qs, urlsplit

COOKIE = "bodycast_token"
TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{1,256}")  # it travels in URLs and a cookie
PUBLIC = ("/static/", "/three/")  # path prefixes served without the token
WEBSOCKET = "/ws"


def host_names(extra=()) -> set[str]:
    """Names the Host header may carry: localhost, this host's name (and NAME.local), ``extra``."""
    names = {"localhost", *(e.lower() for e in extra)}
    try:
        h = socket.gethostname().lower()
        names |= {h, f"{h}.local", socket.getfqdn().lower()}
    except OSError:
        pass
    return names


class Access:
    """``token`` ('' = none; raises ValueError unless it matches :data:`TOKEN_RE`), ``hosts``:
    names the Host header may carry besides :func:`host_names`'."""

    def __init__(self, token: str = "", hosts=()):
        if token and not TOKEN_RE.fullmatch(token):
            raise ValueError("--web-token: use letters, digits and . _ ~ - only (it travels in URLs and a cookie)")
        self.token = token or ""
        self.hosts = host_names(hosts)

    def refusal(self, target: str, headers) -> tuple[str, int] | None:
        """Why a request for ``target`` (path and query) with ``headers`` (a mapping with ``get``)
        is refused, as (reason, HTTP status); None when it may go on."""
        url = urlsplit(target)
        host = headers.get("Host", "")
        if not self.host_ok(host):
            return "bad_host", 403
        if url.path == WEBSOCKET:
            origin = headers.get("Origin")
            if origin is not None and urlsplit(origin).netloc != host:
                return "bad_origin", 403
        elif url.path.startswith(PUBLIC):
            return None
        return None if self._authorised(url.query, headers) else ("token", 401)

    def host_ok(self, host: str) -> bool:
        """``host`` (a Host header: NAME, NAME:PORT, [V6]:PORT) names this server."""
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        name = name.strip("[]").lower()
        if not name:
            return False
        try:
            ipaddress.ip_address(name)
            return True
        except ValueError:
            return name in self.hosts

    def _authorised(self, query: str, headers) -> bool:
        if not self.token:
            return True
        auth = headers.get("Authorization", "")
        offered = (_query_token(query), auth[7:] if auth.startswith("Bearer ") else "",
                   _cookie(headers.get("Cookie", ""), COOKIE))
        return any(self._is_token(x) for x in offered)

    def _is_token(self, x: str) -> bool:
        return bool(x) and hmac.compare_digest(x.encode(), self.token.encode())

    def cookie(self, query: str, secure: bool) -> str | None:
        """The Set-Cookie value for the page opened with the token in its ``query``; None when the
        query carries no token or another one (a request let in by its cookie or header must not
        overwrite that cookie with whatever ``?token=`` says)."""
        if not self._is_token(_query_token(query)):
            return None
        return f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict" + ("; Secure" if secure else "")


def _query_token(query: str) -> str:
    return parse_qs(query).get("token", [""])[0]


def _cookie(header: str, name: str) -> str:
    for part in header.split(";"):
        k, _, v = part.strip().partition("=")
        if k == name:
            return v
    return ""
