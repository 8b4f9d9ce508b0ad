"""Who may use the web page's server (services/viewer/web/access.py): Host names (DNS rebinding),
the WebSocket's Origin, the token by query, header or cookie, and the cookie the page gets."""
import socket

import pytest

from services.viewer.web.access import COOKIE, Access, host_names

HOST = {"Host": "127.0.0.1:8090"}


def test_a_host_is_an_address_or_one_of_this_hosts_names():
    a = Access(hosts=["receiver.lan"])
    for ok in ("127.0.0.1:8090", "192.0.2.7", "[::1]:8090", "[::1]", "localhost:8090", "LOCALHOST",
               "receiver.lan:8090", f"{socket.gethostname()}.local"):
        assert a.host_ok(ok), ok
    for bad in ("", "evil.example:8090", "evil.example", ":8090", "[]", "127.0.0.1.evil.example"):
        assert not a.host_ok(bad), bad
    assert {"localhost", socket.gethostname().lower()} <= host_names()


def test_without_a_token_only_the_host_and_the_websockets_origin_are_checked():
    a = Access()
    assert a.refusal("/config.json", HOST) is None and a.refusal("/ws", HOST) is None
    assert a.refusal("/", {"Host": "evil.example"}) == ("bad_host", 403)
    assert a.refusal("/ws", {**HOST, "Origin": "http://127.0.0.1:8090"}) is None
    assert a.refusal("/ws", {**HOST, "Origin": "http://evil.example"}) == ("bad_origin", 403)
    assert a.refusal("/ws", {**HOST, "Origin": "http://127.0.0.1:9999"}) == ("bad_origin", 403)
    assert a.cookie("token=x", secure=False) is None


def test_a_token_by_query_bearer_or_cookie_and_the_public_files_without():
    a = Access("s3cret")
    for target, headers in (("/?token=s3cret", HOST), ("/model.glb", {**HOST, "Authorization": "Bearer s3cret"}),
                            ("/ws", {**HOST, "Cookie": f"other=1; {COOKIE}=s3cret"}), ("/static/main.js", HOST),
                            ("/three/build/three.module.js", HOST)):
        assert a.refusal(target, headers) is None, target
    for target, headers in (("/", HOST), ("/?token=wrong", HOST), ("/ws", HOST), ("/room.json?token=", HOST),
                            ("/config.json", {**HOST, "Authorization": "Bearer wrong"}),
                            ("/config.json", {**HOST, "Authorization": "s3cret"}),
                            ("/config.json", {**HOST, "Cookie": f"{COOKIE}=s3cre"})):
        assert a.refusal(target, headers) == ("token", 401), target
    # the Host comes first, even for the public files
    assert a.refusal("/static/main.js", {"Host": "evil.example"}) == ("bad_host", 403)


def test_the_cookie_is_set_for_the_right_token_only():
    a = Access("s3cret")
    assert a.cookie("token=s3cret", secure=False) == f"{COOKIE}=s3cret; Path=/; HttpOnly; SameSite=Strict"
    assert a.cookie("token=s3cret", secure=True).endswith("; Secure")
    # a page let in by its cookie but opened with another ?token= keeps its cookie
    assert a.cookie("token=wrong", secure=False) is None and a.cookie("", secure=False) is None


@pytest.mark.parametrize("token", ["has;semicolon", "sp ace", "x" * 257, "é"])
def test_a_token_that_cannot_travel_in_a_url_and_a_cookie_is_refused(token):
    with pytest.raises(ValueError, match="--web-token"):
        Access(token)
