"""The web page's server as a whole (services/viewer/web/server.py): it starts on its own thread and
stops, serves TLS with a self-signed certificate made once, and a taken port is one line, exit 2."""
import json
import socket
import ssl
import threading

import pytest

from services.viewer.web.server import WebServer

from helpers_bus import port_offset, run
from helpers_web import get, serving

OFFSET = port_offset()


def test_it_serves_on_its_own_thread_until_closed_and_frees_its_port():
    s = WebServer(0)
    assert s.stats()["port"] == 0 and s.url() == "http://127.0.0.1:0/"  # (before start: nothing to report)
    port = s.start()
    assert port == s.port > 0 and any(t.name == "bodycast-web" for t in threading.enumerate())
    assert get(f"http://127.0.0.1:{port}/config.json")[0] == 200
    st = s.stats()
    assert (st["browsers"], st["poses_published"], st["bytes_per_pose"], st["model"]) == (0, 0, None, False)
    s.close()
    assert not any(t.name == "bodycast-web" for t in threading.enumerate())
    with socket.socket() as again:  # free again: no listener left behind (a closed connection's
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT may stay, as it does)
        again.bind(("127.0.0.1", port))
        again.listen()
    s.publish_pose(b"x", 1, 0)  # after close: nothing to do, no error


def test_its_address():
    assert WebServer(8090, bind="0.0.0.0", token="t0k").url() == "http://127.0.0.1:8090/?token=t0k"
    assert WebServer(8090, bind="::1").url() == "http://[::1]:8090/"
    assert WebServer(8090).url("receiver.lan") == "http://receiver.lan:8090/"
    with pytest.raises(ValueError, match="--web-token"):
        WebServer(0, token="has;semicolon")


def test_tls_with_a_self_signed_certificate_made_once(tmp_path):
    from services.viewer.web.tls import ensure_certificate, server_context
    cert, key, made = ensure_certificate(tmp_path / "tls", ["192.0.2.7", "receiver.lan"])
    assert made and (key.stat().st_mode & 0o777) == 0o600
    assert ensure_certificate(tmp_path / "tls", ["192.0.2.7", "receiver.lan"])[2] is False  # kept
    from cryptography import x509
    san = x509.load_pem_x509_certificate(cert.read_bytes()).extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert {"localhost", "receiver.lan"} <= set(san.get_values_for_type(x509.DNSName))
    assert {"127.0.0.1", "192.0.2.7"} <= {str(a) for a in san.get_values_for_type(x509.IPAddress)}
    with serving(ssl=server_context(tmp_path / "tls"), token="t0k") as s:
        ctx = ssl.create_default_context(cafile=str(cert))
        code, headers, body = get(f"https://127.0.0.1:{s.port}/?token=t0k", context=ctx)
        assert code == 200 and headers["Set-Cookie"].endswith("; Secure")  # (a cookie for HTTPS only)
        code, _, body = get(f"https://127.0.0.1:{s.port}/config.json?token=t0k", context=ctx)
        assert code == 200 and json.loads(body)["pose"]["bytes"] == 172
        assert s.url().startswith("https://") and s.stats()["tls"] is True


def test_a_taken_web_port_is_one_line_and_exit_2():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = run(["viewer", "--web", str(port)], OFFSET + 150, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(port) in r.stderr
    r = run(["viewer", "--web", "70000"], OFFSET + 150, timeout=60)
    assert r.returncode == 2 and "1..65535" in r.stderr
