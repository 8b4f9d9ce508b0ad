"""A receiver that stops reading for a while must not abort inside libzmq (libzmq#3937, #3596).

With ZMTP heartbeats on a SUB socket (:func:`bodycast.bus.link_hook`) whose receive pipe is full
(RCVHWM reached while the application does not read), libzmq stops reading the TCP connection, so
it cannot see the peer's PONGs; the heartbeat timeout drops a healthy connection, libzmq reconnects,
and a stale "activate write" command restarts input on the new engine: ``Assertion failed:
_input_stopped (src/stream_engine_base.cpp:396)``, SIGABRT. Seen in the viewer under load.

The receiver runs in a child process (an abort must not take pytest down): a viewer's bus and
net.skeleton subscription (same hooks, same high-water mark), fed by a real publisher at 5x the
topic's rate with real-sized frames; it stalls longer than the heartbeat timeout several times
and must exit 0 having received after every stall. No timing is asserted: a busy machine only
makes the stalls relatively longer, which is the case under test.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

import helpers_bus as h
from bodycast.bus import Bus

BASE = 21000 + h.port_offset() % 20000
CYCLES = 6
STALL_S = 2.5  # > the heartbeat timeout (1 s) plus the time the pipe takes to fill

# The receiver: read for 0.5 s, stall (sleep without reading), repeat; one JSON line per cycle.
CHILD = r"""
import json, sys, time
from bodycast.bus import Bus, link_hook, receiver_hook
ep, cycles, stall_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
bus = Bus("viewer", hook=receiver_hook(link_hook(None, 1000)))
sub = bus.subscribe("net.skeleton", endpoint=ep)
print(json.dumps({"rcvhwm": sub.sock.rcvhwm}), flush=True)
end = time.monotonic() + 20
while not bus.stats["net.skeleton"].messages and time.monotonic() < end:
    bus.poll(50)
for cycle in range(cycles):
    got, end = 0, time.monotonic() + 0.5
    while time.monotonic() < end:
        got += len(bus.poll(20))
    print(json.dumps({"cycle": cycle, "got": got}), flush=True)
    time.sleep(stall_s)
got, end = 0, time.monotonic() + 3
while not got and time.monotonic() < end:  # after the last stall: still receiving
    got += len(bus.poll(20))
print(json.dumps({"cycle": cycles, "got": got, "drops": bus.drops.total()}), flush=True)
bus.close()
"""


def test_a_receiver_that_stalls_past_the_heartbeat_timeout_keeps_receiving():
    ep = f"tcp://127.0.0.1:{BASE}"
    tx = Bus("streamer")
    pub = tx.publisher("net.skeleton", endpoint=ep)
    rng = np.random.default_rng(1)
    child = subprocess.Popen([sys.executable, "-c", CHILD, ep, str(CYCLES), str(STALL_S)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    seq = 0
    try:
        # 5x the stream's 30 Hz, realistic frames (the skeleton codec's ~70-byte payload)
        while child.poll() is None:
            seq += 1
            pub.send_parts(h.encoded("net.skeleton", seq, rng))
            tx.poll(6.6)
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        tx.close()
    lines = [json.loads(x) for x in out.splitlines() if x.startswith("{")]
    assert child.returncode == 0, f"receiver exited {child.returncode} (-6: libzmq abort) after {lines}: {err[-2000:]}"
    cycles = [x for x in lines if "cycle" in x]
    assert len(cycles) == CYCLES + 1
    assert all(c["got"] > 0 for c in cycles), cycles  # messages after every stall
