"""``bodycast health SERVICE``: exit 0 when the service answers and reports ok (compose healthcheck)."""
from __future__ import annotations

import json

from bodycast import registry
from bodycast.service import health_check


def add_arguments(p):
    p.add_argument("service", choices=sorted(registry.load().services))
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the answer")
    p.add_argument("--json", action="store_true", help="print the whole status")


def run(args) -> int:
    st = health_check(args.service, args.timeout)
    if st is None:
        print(f"{args.service}: no answer within {args.timeout} s")
        return 1
    if args.json:
        print(json.dumps(st, indent=1))
    else:
        stale = ", ".join(st.get("stale_inputs", [])) or "none"
        print(f"{args.service}: {'ok' if st.get('ok') else 'NOT OK'}, up {st.get('uptime_s')} s, stale inputs: {stale}")
    return 0 if st.get("ok") else 1
