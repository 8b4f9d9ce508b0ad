"""Two "hosts" on one machine: network namespaces joined by a shaped point-to-point link
(:class:`TwoHosts`), and the user-space netem it falls back to on kernels without ``sch_netem``;
:class:`OneHost` is the same pair of ends on loopback, without the link.

:class:`TwoHosts` makes namespaces ``ns_s`` (sender) and ``ns_r`` (receiver) and joins them by a
veth pair shaped with ``tc netem`` on both ends; on kernels without sch_netem (this machine's
Firecracker kernel has only pfifo/tbf/htb) the same link is emulated in user space through two
TUN devices by this module run as a program (``mode`` says which one is in use). Addresses are a
random private /30 that exists only inside the two namespaces; both are deleted on exit. Needs
root and ``ip netns`` (:func:`can_make_namespaces` says why not).

The emulator::

    python -m benchmarks.lib.netem --ns-a NS1 --ns-b NS2 --ip-a 10.199.0.1 --ip-b 10.199.0.2 \\
        --rate-mbit 6.38 --delay-ms 20 --loss 0.01

Each direction behaves like ``tc qdisc add ... netem rate R delay D loss L limit 1000``: a packet
is dropped with probability L on arrival, otherwise queued (at most 1000 packets), serialised at R
(its bytes * 8 / R after the previous packet leaves) and delivered D after it leaves. TUN devices
carry plain IP packets with software checksums (no offloads), so real TCP runs over it. The
devices are created in this process's namespace, moved into NS1 / NS2 and addressed there.
SIGUSR1 cuts the link (every packet in either direction is dropped, as if the cable were pulled;
what is already queued still arrives) and SIGUSR2 restores it (:meth:`TwoHosts.cut`). Runs
SCHED_FIFO when allowed (netem lives in softirq context; a starved emulator would add queueing
that the link does not have). Prints ``ready`` on stdout, then runs until SIGTERM, and prints its
counters on stderr when it stops.
"""
from __future__ import annotations

import argparse
import fcntl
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
PY = sys.executable


# ---------------------------------------------------------------- the emulator (a program)
def open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    return fd


def sh(*a):
    subprocess.run(a, check=True, capture_output=True)


class Direction:
    """One direction of the link: loss on arrival, a FIFO of at most ``limit`` packets, serialised
    at ``rate_bps``, delivered ``delay_s`` after leaving."""

    def __init__(self, rate_bps: float, delay_s: float, loss: float, limit: int, rng: random.Random):
        self.rate, self.delay, self.loss, self.limit, self.rng = rate_bps, delay_s, loss, limit, rng
        self.link_free = 0.0
        self.inflight: deque = deque()  # (deliver_at, leave_at, packet), FIFO = deliver order
        self.sent = self.lost = self.overflow = self.cut = 0
        self.max_wait_s = 0.0  # longest queueing (before serialisation) seen

    def arrive(self, pkt: bytes, now: float, down: bool = False) -> None:
        if down:
            self.cut += 1
            return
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
    p = argparse.ArgumentParser(prog="python -m benchmarks.lib.netem")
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
    for n, ns, ip in ((names[0], a.ns_a, a.ip_a), (names[1], a.ns_b, a.ip_b)):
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
    stop, down = [], [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGUSR1, lambda *_: down.__setitem__(0, True))
    signal.signal(signal.SIGUSR2, lambda *_: down.__setitem__(0, False))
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
                    dirs[i].arrive(pkt, now, down[0])
        for i, d in enumerate(dirs):
            for pkt in d.due(time.monotonic()):
                try:
                    os.write(fds[1 - i], pkt)
                    d.sent += 1
                except OSError:
                    pass
    print("; ".join(f"{n} sent {d.sent} lost {d.lost} cut {d.cut} overflow {d.overflow} max queue {d.max_wait_s * 1000:.1f} ms"
                    for n, d in zip(("a->b", "b->a"), dirs)), file=sys.stderr)
    return 0


# ---------------------------------------------------------------- two hosts on one machine
def _ip(*a, check=True):
    return subprocess.run(["ip", *a], capture_output=True, text=True, check=check)


def can_make_namespaces() -> str:
    """"" when this process can make network namespaces, else why not."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"bcprobe{os.getpid()}"
    r = _ip("netns", "add", name, check=False)
    if r.returncode != 0:
        return f"ip netns add failed: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return ""


class TwoHosts:
    """ns_s <-> ns_r: a veth pair with tc netem on both ends, or the user-space emulator over
    TUN devices where the kernel has no sch_netem (see the module docstring). A context manager;
    ``ip_s`` / ``ip_r`` are the two ends' addresses, ``s`` / ``r`` the namespaces' names."""

    def __init__(self, rate_mbit: float = 6.38, delay_ms: float = 20, loss: float = 0.01, seed: int = 1):
        tag = f"{os.getpid() % 10000}{random.randrange(100)}"
        self.s, self.r = f"bcs{tag}", f"bcr{tag}"
        self.vs, self.vr = f"vbs{tag}", f"vbr{tag}"
        x = random.randrange(0, 63) * 4
        net = f"10.199.{random.randrange(256)}"
        self.ip_s, self.ip_r = f"{net}.{x + 1}", f"{net}.{x + 2}"
        self.rate_mbit, self.delay_ms, self.loss, self.seed = rate_mbit, delay_ms, loss, seed
        self.mode = None
        self.emu = None
        self.emu_stats = None
        self.netem_error = ""

    def __enter__(self):
        try:
            _ip("netns", "add", self.s)
            _ip("netns", "add", self.r)
            if not self._veth_netem():
                self._user_netem()
        except Exception:
            self.__exit__()
            raise
        return self

    def _veth_netem(self) -> bool:
        _ip("link", "add", self.vs, "netns", self.s, "type", "veth", "peer", "name", self.vr, "netns", self.r)
        for ns, dev, addr in ((self.s, self.vs, self.ip_s), (self.r, self.vr, self.ip_r)):
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            r = subprocess.run(["ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", dev, "root", "netem",
                                "rate", f"{self.rate_mbit}mbit", "delay", f"{self.delay_ms}ms",
                                "loss", f"{self.loss * 100}%"], capture_output=True, text=True)
            if r.returncode != 0:
                _ip("-n", self.s, "link", "del", self.vs, check=False)
                self.netem_error = r.stderr.strip()
                return False
        self.mode = "tc netem on a veth pair"
        return True

    def _user_netem(self):
        self.emu = subprocess.Popen([PY, "-m", "benchmarks.lib.netem", "--ns-a", self.s, "--ns-b", self.r,
                                     "--ip-a", self.ip_s, "--ip-b", self.ip_r, "--rate-mbit", str(self.rate_mbit),
                                     "--delay-ms", str(self.delay_ms), "--loss", str(self.loss), "--seed", str(self.seed)],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=_root(),
                                    env=dict(os.environ, PYTHONPATH=_root() + os.pathsep + os.environ.get("PYTHONPATH", "")))
        line = self.emu.stdout.readline().strip()
        if line != "ready":
            raise RuntimeError(f"user-space netem did not start: {self.emu.stderr.read()[-500:]}")
        self.mode = f"user-space netem over TUN (tc netem unavailable: {self.netem_error})"

    def cut(self, down: bool) -> None:
        """Pull (True) or restore (False) the link, both directions."""
        if self.emu is not None:
            self.emu.send_signal(signal.SIGUSR1 if down else signal.SIGUSR2)
        else:
            for ns, dev in ((self.s, self.vs), (self.r, self.vr)):
                subprocess.run(["ip", "netns", "exec", ns, "tc", "qdisc", "change", "dev", dev, "root", "netem",
                                "rate", f"{self.rate_mbit}mbit", "delay", f"{self.delay_ms}ms",
                                "loss", "100%" if down else f"{self.loss * 100}%"], capture_output=True, check=True)

    def __exit__(self, *exc):
        if self.emu is not None and self.emu.poll() is None:
            self.emu.terminate()
            try:
                self.emu_stats = self.emu.communicate(timeout=5)[1].strip()
            except subprocess.TimeoutExpired:
                self.emu.kill()
        for ns in (self.s, self.r):
            _ip("netns", "del", ns, check=False)

    def spawn(self, ns: str, args: list, env: dict, **kw) -> subprocess.Popen:
        """``python ARGS`` inside namespace ``ns``. The two "hosts" share this machine's CPUs with
        everything else running on it; nice -10 stands in for hosts of their own (the link
        emulator itself runs SCHED_FIFO)."""
        return subprocess.Popen(["nice", "-n", "-10", "ip", "netns", "exec", ns, PY, *args], env=env, cwd=_root(), **kw)


class OneHost:
    """Both ends on this host's loopback, no link between them: a stand-in for :class:`TwoHosts`
    with its interface (``s`` / ``r``, ``ip_s``, ``spawn``, ``mode``), so a benchmark runs the same
    pipeline with and without the link. ``port_offset``: the pipeline's ``BODYCAST_PORT_OFFSET``
    (one host: keep it off other systems' ports). No cut."""

    s = r = None
    ip_s = ip_r = "127.0.0.1"
    mode = "loopback"
    emu_stats = None

    def __init__(self, port_offset: int):
        self.port_offset = port_offset

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def cut(self, down: bool) -> None:
        raise NotImplementedError("one host has no link to cut")

    def spawn(self, ns, args: list, env: dict, **kw) -> subprocess.Popen:
        """``python ARGS`` here, at the priority :meth:`TwoHosts.spawn` gives (nice -10, as root)."""
        nice = ["nice", "-n", "-10"] if os.geteuid() == 0 else []
        return subprocess.Popen([*nice, PY, *args], env=env, cwd=_root(), **kw)


def _root() -> str:
    from bodycast import paths
    return str(paths.ROOT)


if __name__ == "__main__":
    sys.exit(main())
