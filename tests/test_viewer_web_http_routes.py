"""The web page's HTTP routes (services/viewer/web/http_routes.py) on a real server: what needs the
token and what is public, nothing served from outside its folders, the model and room once there
is one, one Cache-Control per response."""
import json

import pytest
from websockets.exceptions import InvalidStatus

from bodycast import demo_person
from services.viewer.web.http_routes import THREE

from helpers_web import get, serving, until, ws_session


def test_the_server_binds_loopback_and_wants_its_token():
    with serving(token="s3cret-token") as s:
        assert s.bind == "127.0.0.1" and s._server.sockets[0].getsockname()[0] == "127.0.0.1"
        base = f"http://127.0.0.1:{s.port}"
        assert get(base + "/")[0] == 401
        assert get(base + "/config.json")[0] == 401
        assert get(base + "/model.glb")[0] == 401
        code, headers, body = get(base + "/?token=s3cret-token")
        assert code == 200 and b"main.js" in body
        cookie = headers["Set-Cookie"]
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        assert "default-src 'self'" in headers["Content-Security-Policy"]
        assert get(base + "/config.json", {"Cookie": cookie.split(";")[0]})[0] == 200
        assert get(base + "/config.json", {"Authorization": "Bearer s3cret-token"})[0] == 200
        assert get(base + "/config.json", {"Authorization": "Bearer wrong"})[0] == 401
        # a page let in by its cookie and opened with a wrong ?token= keeps its cookie
        code, headers, _ = get(base + "/?token=wrong", {"Cookie": cookie.split(";")[0]})
        assert code == 200 and headers["Set-Cookie"] is None
        # the page's code is public; nothing outside its folders is served
        code, headers, _ = get(base + "/static/main.js")
        assert code == 200 and headers["Content-Type"].startswith("text/javascript")
        for bad in ("/static/../server.py", "/static/%2e%2e/server.py", "/three/../../../etc/passwd",
                    "/three/examples/jsm/../../../../etc/passwd", "/static/.hidden", "/three/three.min.js"):
            assert get(base + bad)[0] == 404, bad
        assert get(base + "/server.py", {"Authorization": "Bearer s3cret-token"})[0] == 404
        # a page of another site whose name was re-pointed at this address (DNS rebinding)
        assert get(base + "/static/main.js", {"Host": f"evil.example:{s.port}"})[0] == 403
        assert get(base + "/static/main.js", {"Host": f"localhost:{s.port}"})[0] == 200
        # the WebSocket: token, then origin
        ws = f"ws://127.0.0.1:{s.port}/ws"
        with pytest.raises(InvalidStatus) as e:
            ws_session(ws)
        assert e.value.response.status_code == 401
        with pytest.raises(InvalidStatus) as e:
            ws_session(ws + "?token=s3cret-token", headers={"Origin": "http://evil.example"})
        assert e.value.response.status_code == 403
        assert ws_session(ws + "?token=s3cret-token") is not None
        st = s.stats()
        assert st["refused"] == {"token": 5, "bad_origin": 1, "bad_host": 1} and st["token"] is True
        assert st["http"]["ws"] == 1 and st["http"]["not_found"] == 7 and st["http"]["code"] == 2


def test_the_model_and_room_once_the_viewer_has_one_and_the_latency_samples():
    model = demo_person.body_model()
    with serving() as s:
        base = f"http://127.0.0.1:{s.port}"
        assert get(base + "/model.glb")[0] == 503 and get(base + "/room.json")[0] == 503
        s.set_model(model, {"bounds": [0, 1, 0, 1, 0, 1]}, {"eye": [0, 1.6, 0]})
        assert until(lambda: get(base + "/room.json")[0] == 200)
        code, headers, body = get(base + "/model.glb")
        assert code == 200 and headers["Content-Type"] == "model/gltf-binary" and body[:4] == b"glTF"
        assert headers["X-Scan-Id"] == str(model.scan_id)
        assert json.loads(get(base + "/room.json")[2]) == {"bounds": [0, 1, 0, 1, 0, 1]}
        assert json.loads(get(base + "/config.json")[2])["pose"]["bytes"] == 172
        assert json.loads(get(base + "/latency.json?since=0")[2]) == {"send": [], "applied": [], "shown": []}
        assert get(base + "/latency.json?since=soon")[0] == 400
        assert s.stats()["model"] is True


@pytest.mark.skipif(not (THREE / "build" / "three.module.js").is_file(), reason=f"{THREE}: libjs-three not installed")
def test_three_js_is_cached_a_day_and_everything_else_not_at_all():
    with serving() as s:
        base = f"http://127.0.0.1:{s.port}"
        code, headers, _ = get(base + "/three/build/three.module.js")
        assert code == 200 and headers.get_all("Cache-Control") == ["max-age=86400"]
        assert get(base + "/static/main.js")[1].get_all("Cache-Control") == ["no-store"]
        assert get(base + "/config.json")[1].get_all("Cache-Control") == ["no-store"]
