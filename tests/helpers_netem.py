"""A user-space netem for kernels without ``sch_netem``: a point-to-point link between two network
namespaces through two TUN devices, with rate, one-way delay and random loss in each direction.

    python tests/helpers_netem.py --ns-a NS1 --ns-b NS2 --ip-a 10.199.0.1 --ip-b 10.199.0.2 \
        --rate-mbit 6.38 --delay-ms 20 --loss 0.01

Each direction behaves like ``tc qdisc add ... netem rate R delay D loss L limit 1000``: a packet
is dropped with probability L on arrival, otherwise queued (at most 1000 packets), serialised at R
(its bytes * 8 / R after the previous packet leaves) and delivered D after it leaves. TUN devices
carry plain IP packets with software checksums (no offloads), so real TCP runs over it. The
devices are created in this process's namespace, moved into NS1 / NS2 and addressed there (a /30
existing only inside those namespaces). Runs SCHED_FIFO when allowed (netem lives in softirq
context; a starved emulator would add queueing that the link does not have). Prints ``ready`` on
stdout, then runs until SIGTERM.
"""
from __future__ import annotations

import argparse
import fcntl
import heapq
import os
import random
import select
import signal
import struct
import subprocess
import sys
import time
from collections import deque

TUNSETIFF = 0x400454CA
IFF_TUN, IFF_NO_PI = 0x0001, 0x1000


def open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    return fd


def sh(*a):
    subprocess.run(a, check=True, capture_output=True)


class Direction:
    def __init__(self, rate_bps: float, delay_s: float, loss: float, limit: int, rng: random.Random):
        self.rate, self.delay, self.loss, self.limit, self.rng = rate_bps, delay_s, loss, limit, rng
        self.link_free = 0.0
        self.inflight: deque = deque()  # (deliver_at, leave_at, packet), FIFO = deliver order
        self.sent = self.lost = self.overflow = 0
        self.max_wait_s = 0.0  # longest queueing (before serialisation) seen

    def arrive(self, pkt: bytes, now: float) -> None:
        if self.rng.random() < self.loss:
            self.lost += 1
            return
        queued = sum(1 for _, leave, _ in self.inflight if leave > now)
        if queued >= self.limit:
            self.overflow += 1
            return
        self.max_wait_s = max(self.max_wait_s, self.link_free - now)
        leave = max(now, self.link_free) + len(pkt) * 8 / self.rate
        self.link_free = leave
        self.inflight.append((leave + self.delay, leave, pkt))

    def due(self, now: float) -> list[bytes]:
        out = []
        while self.inflight and self.inflight[0][0] <= now:
            out.append(self.inflight.popleft()[2])
        return out

    def next_at(self) -> float | None:
        return self.inflight[0][0] if self.inflight else None


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--ns-a", required=True)
    p.add_argument("--ns-b", required=True)
    p.add_argument("--ip-a", required=True)
    p.add_argument("--ip-b", required=True)
    p.add_argument("--rate-mbit", type=float, default=6.38)
    p.add_argument("--delay-ms", type=float, default=20.0)
    p.add_argument("--loss", type=float, default=0.01)
    p.add_argument("--limit", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args(argv)
    tag = f"{os.getpid() % 100000}"
    names = (f"bta{tag}", f"btb{tag}")
    fds = [open_tun(n) for n in names]
    for n, ns, ip, peer in ((names[0], a.ns_a, a.ip_a, a.ip_b), (names[1], a.ns_b, a.ip_b, a.ip_a)):
        sh("ip", "link", "set", "dev", n, "netns", ns)
        sh("ip", "-n", ns, "addr", "add", f"{ip}/30", "dev", n)
        sh("ip", "-n", ns, "link", "set", "dev", n, "up")
        sh("ip", "-n", ns, "link", "set", "lo", "up")
    try:  # netem runs in the kernel's softirq; give the emulator the CPU whenever it wants it
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
    except (OSError, AttributeError):
        pass
    rng = random.Random(a.seed)
    dirs = [Direction(a.rate_mbit * 1e6, a.delay_ms / 1000, a.loss, a.limit, rng) for _ in range(2)]
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print("ready", flush=True)
    while not stop:
        now = time.monotonic()
        nxt = [t for t in (d.next_at() for d in dirs) if t is not None]
        timeout = max(0.0, min(nxt) - now) if nxt else 0.05
        try:
            r, _, _ = select.select(fds, [], [], min(timeout, 0.05))
        except InterruptedError:
            continue
        now = time.monotonic()
        for i, fd in enumerate(fds):
            if fd in r:
                while True:
                    try:
                        pkt = os.read(fd, 65536)
                    except BlockingIOError:
                        break
                    dirs[i].arrive(pkt, now)
        for i, d in enumerate(dirs):
            for pkt in d.due(time.monotonic()):
                try:
                    os.write(fds[1 - i], pkt)
                    d.sent += 1
                except OSError:
                    pass
    print("; ".join(f"{n} sent {d.sent} lost {d.lost} overflow {d.overflow} max queue {d.max_wait_s * 1000:.1f} ms"
                    for n, d in zip(("a->b", "b->a"), dirs)), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
