"""``bodycast capture front|back|reset``: select the current frame as a scan view (manual override).

Talks to the running segmenter over its control socket (services/segmenter/control.py). ``front``
or ``back`` takes the segmenter's latest view; once both are set, ``scan.capture`` is published
(mode ``manual``); repeating either replaces that view and publishes a new capture. ``reset``
clears both and re-arms the automatic selection. ``status`` prints the current choice.
"""
from __future__ import annotations

import dataclasses
import json
import sys

from bodycast import registry

from . import control

DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("what", choices=control.COMMANDS, help="front, back, reset or status")
    p.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for the segmenter's answer")
    p.add_argument("--json", action="store_true", help="print the whole reply as JSON")
    p.add_argument("--host", default=None, help="host the segmenter runs on (env BODYCAST_HOST_SEGMENTER / BODYCAST_HOST)")
    p.add_argument("--port-offset", default=None, help="added to the registry port (env BODYCAST_PORT_OFFSET)")


def run(args) -> int:
    net = registry.Network.from_env()
    if getattr(args, "host", None):
        net = dataclasses.replace(net, hosts=net.hosts + (("segmenter", args.host),))
    if getattr(args, "port_offset", None) is not None:
        net = dataclasses.replace(net, port_offset=int(args.port_offset))
    reply = control.request(args.what, args.timeout, net=net)
    if reply is None:
        print(f"capture {args.what}: the segmenter did not answer on {control.endpoint(net=net)} within {args.timeout} s",
              file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(reply, indent=1))
    elif not reply.get("ok"):
        print(f"capture {args.what}: {reply.get('error')}", file=sys.stderr)
    else:
        def side(name):
            v = reply.get(name)
            return f"{name} seq {v['seq']} ({reply.get(name + '_mode')})" if v else f"{name} not set"
        pub = f", published capture {reply['capture_id']}" if reply.get("published") else ""
        print(f"capture {args.what}: {side('front')}, {side('back')}{pub}")
    return 0 if reply.get("ok") else 1
