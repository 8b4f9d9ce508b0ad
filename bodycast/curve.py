"""CURVE keys for encrypted streaming: ``bodycast keys generate``, loading, and Bus socket hooks.

Key material comes from files or the environment:

* a key pair: a ZeroMQ certificate file written by ``bodycast keys generate`` (``NAME.key_secret``
  holds both keys, ``NAME.key`` only the public one), or a Z85 string (40 characters) of the
  secret key, e.g. from an environment variable (the public key is derived from it);
* a public key: a ``.key``/``.key_secret`` certificate file or a Z85 string;
* an allow-list: a folder of public certificate files (``*.key``), or Z85 public keys separated
  by commas.

Sender side (:func:`server_hook`): every publisher socket (``"pub"``) becomes a CURVE server with
ZAP domain ``bodycast``; a :class:`zmq.auth.thread.ThreadAuthenticator` on the context accepts
only allow-listed client keys, and logs and counts every refusal (a refused client's handshake
fails, so it receives nothing). Receiver side (:func:`client_hook`): every subscriber socket
(``"sub"``) becomes a CURVE client of the given server key. Use them as ``Bus(name, hook=...)``.
Relays take both (:func:`relay_hooks`).
"""
from __future__ import annotations

import argparse
import logging
import os
import threading
from collections import Counter
from pathlib import Path

import zmq
import zmq.auth
from zmq.auth.thread import ThreadAuthenticator

from .log import event

log = logging.getLogger("bodycast.curve")
ZAP_DOMAIN = "bodycast"
DESCRIPTION = """Generate CURVE key pairs for encrypted streaming.

  bodycast keys generate --out keys/ --name streamer   -> keys/streamer.key, keys/streamer.key_secret
  bodycast keys generate --out keys/ --name viewer1

Give the streamer its .key_secret (BODYCAST_STREAMER_CURVE_SECRET) and a folder holding the
receivers' .key files (BODYCAST_STREAMER_CURVE_ALLOW); give each receiver its own .key_secret
(BODYCAST_VIEWER_CURVE_SECRET) and the streamer's .key (BODYCAST_VIEWER_CURVE_SERVER). Secret files are written with mode 0600."""


class KeyConfigError(ValueError):
    pass


_Z85 = set("0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#")


def _is_z85_key(s: str) -> bool:
    """A 40-character Z85 string that is not the name of an existing file."""
    return len(s) == 40 and set(s) <= _Z85 and not os.path.exists(s)


def generate(folder: str | os.PathLike, name: str) -> tuple[Path, Path]:
    """Write NAME.key (public) and NAME.key_secret (public + secret, mode 0600) into folder."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    pub, sec = zmq.auth.create_certificates(str(d), name)
    os.chmod(sec, 0o600)
    return Path(pub), Path(sec)


def load_pair(spec: str) -> tuple[bytes, bytes]:
    """(public, secret) Z85 bytes from a .key_secret file or a Z85 secret-key string."""
    spec = spec.strip()
    if _is_z85_key(spec):
        sec = spec.encode()
        return zmq.curve_public(sec), sec
    p = Path(spec)
    if not p.exists():
        raise KeyConfigError(f"CURVE key pair {spec!r}: no such file and not a 40-character Z85 key")
    pub, sec = zmq.auth.load_certificate(str(p))
    if not sec:
        raise KeyConfigError(f"{p} holds no secret key (want the .key_secret file)")
    return pub, sec


def load_public(spec: str) -> bytes:
    """Z85 public key from a certificate file or a Z85 string."""
    spec = spec.strip()
    if _is_z85_key(spec):
        return spec.encode()
    p = Path(spec)
    if not p.exists():
        raise KeyConfigError(f"CURVE public key {spec!r}: no such file and not a 40-character Z85 key")
    pub, _ = zmq.auth.load_certificate(str(p))
    return pub


def load_allow(spec: str) -> set[bytes]:
    """Allowed client public keys (Z85 bytes) from a folder of .key files or comma-separated keys."""
    spec = spec.strip()
    if not spec:
        return set()
    p = Path(spec)
    if p.is_dir():
        return {k for k in zmq.auth.load_certificates(str(p))}
    return {load_public(s) for s in spec.split(",") if s.strip()}


class Allow:
    """The ZAP credentials provider: checks client keys, logs and counts refusals (thread-safe)."""

    def __init__(self, keys: set[bytes], service: str = ""):
        self.keys = set(keys)
        self.service = service
        self.refused: Counter = Counter()
        self.accepted = 0
        self._lock = threading.Lock()

    def callback(self, domain, key) -> bool:
        k = key if isinstance(key, bytes) else str(key).encode()
        ok = k in self.keys
        with self._lock:
            if ok:
                self.accepted += 1
            else:
                self.refused[k.decode(errors="replace")] += 1
                n = self.refused[k.decode(errors="replace")]
        if not ok and (n <= 3 or n % 100 == 0):
            event(log, logging.WARNING, "refused a receiver with an unknown CURVE key", service=self.service,
                  client_key=k.decode(errors="replace"), refusals=n)
        return ok


_auths: dict[int, ThreadAuthenticator] = {}


def start_authenticator(ctx: zmq.Context, allow: Allow) -> ThreadAuthenticator:
    """One ThreadAuthenticator per context (restarted with the new allow-list if called again)."""
    old = _auths.pop(id(ctx), None)
    if old is not None:
        old.stop()
    auth = ThreadAuthenticator(ctx)
    auth.start()
    auth.configure_curve_callback(domain=ZAP_DOMAIN, credentials_provider=allow)
    _auths[id(ctx)] = auth
    return auth


def stop_authenticator(ctx: zmq.Context) -> None:
    a = _auths.pop(id(ctx), None)
    if a is not None:
        a.stop()


def server_hook(public: bytes, secret: bytes, allow: Allow | None, ctx: zmq.Context):
    """Bus hook making publisher sockets CURVE servers; with ``allow`` only listed clients pass
    (ZAP). Starts the authenticator on ``ctx`` now."""
    if allow is not None:
        start_authenticator(ctx, allow)

    def hook(sock: zmq.Socket, kind: str) -> None:
        if kind == "pub":
            sock.curve_server = True
            sock.curve_publickey = public
            sock.curve_secretkey = secret
            sock.zap_domain = ZAP_DOMAIN.encode()
    return hook


def client_hook(public: bytes, secret: bytes, server_public: bytes):
    """Bus hook making subscriber sockets CURVE clients of ``server_public``."""
    def hook(sock: zmq.Socket, kind: str) -> None:
        if kind == "sub":
            sock.curve_publickey = public
            sock.curve_secretkey = secret
            sock.curve_serverkey = server_public
    return hook


def relay_hooks(server: tuple | None, client: tuple | None):
    """One hook for a relay: ``pub`` sockets use ``server_hook(*server)``, ``sub`` sockets
    ``client_hook(*client)`` (either may be None = plaintext on that side)."""
    sh = server_hook(*server) if server else None
    ch = client_hook(*client) if client else None

    def hook(sock, kind):
        if kind == "pub" and sh:
            sh(sock, kind)
        elif kind == "sub" and ch:
            ch(sock, kind)
    return hook


def client_settings(who: str) -> list:
    """The two settings of a CURVE client (a viewer, a tap, a recorder attached to an encrypted
    streamer): its own key pair and the server's public key. ``who`` names it in the docs."""
    from .config import Setting
    return [Setting("curve_secret", "", f"{who}'s CURVE key pair (.key_secret file or Z85 secret); empty = no encryption"),
            Setting("curve_server", "", "the streamer's CURVE public key (.key file or Z85), needed with curve_secret")]


def from_config(cfg, ctx: zmq.Context, service: str, side: str):
    """Hook + description from settings ``curve_secret``, ``curve_allow`` (server side) or
    ``curve_server`` (client side). Returns (hook or None, Allow or None)."""
    sec = getattr(cfg, "curve_secret", "") or ""
    if not sec:
        return None, None
    pub, secret = load_pair(sec)
    if side == "server":
        allow = Allow(load_allow(getattr(cfg, "curve_allow", "") or ""), service)
        return server_hook(pub, secret, allow, ctx), allow
    server = getattr(cfg, "curve_server", "") or ""
    if not server:
        v = f"BODYCAST_{service.upper()}_CURVE"
        raise KeyConfigError(f"{v}_SERVER (the sender's public key) is needed with {v}_SECRET")
    return client_hook(pub, secret, load_public(server)), None


# ---------------------------------------------------------------- CLI: bodycast keys
def add_arguments(p: argparse.ArgumentParser):
    sub = p.add_subparsers(dest="action", required=True)
    g = sub.add_parser("generate", help="write NAME.key and NAME.key_secret")
    g.add_argument("--out", default="keys", help="folder (default keys/)")
    g.add_argument("--name", default="bodycast", help="file name stem (default bodycast)")
    s = sub.add_parser("show", help="print the Z85 public key of a certificate file")
    s.add_argument("path")


def run(args) -> int:
    if args.action == "generate":
        pub, sec = generate(args.out, args.name)
        print(f"public key: {pub}\nsecret key: {sec} (keep private)\nZ85 public: {load_public(str(pub)).decode()}")
        return 0
    print(load_public(args.path).decode())
    return 0
