"""The viewer's web page (``bodycast viewer --web PORT``): the same room and animated body in a
browser, WebXR ``immersive-vr`` on a headset.

* ``server.py`` the server's life (its thread and loop, start, stop) and figures; it puts together
  ``access.py`` (the token / Host / Origin policy), ``http_routes.py`` (the page, its files, the
  JSON, the model), ``pose_socket.py`` (the ``/ws`` WebSocket: fan-out, pings, what pages send
  back), ``connection.py`` (one page's pose slot, flow control and clock offset) and
  ``latency.py`` (frame at the viewer -> pose sent / applied / shown);
* the messages: ``pose_message.py`` (the binary pose), ``link_messages.py`` (the others: PING,
  APPLIED, SHOWN, STATS, PONG, the scan and status texts); ``model_glb.py`` (the body model as
  the page's glTF); ``page.py`` (the JSON the page is configured with);
* ``bridge.py`` (viewer state -> server), ``start.py`` (the server from the settings), ``tls.py``
  (self-signed certificate), ``static/`` (the page's ES modules; three.js comes from Debian's
  libjs-three)."""
