#!/usr/bin/env python
"""Write ``tests/recordings/synthetic-skeleton.npz``: 120 frames (4 s at 30 fps) of one moving body as a
Kinect v2 gives it, for the skeleton codec's tests (they run without ``../shared``).

The body is the synthetic sensor's (``services/sensor/synthetic``: the MakeHuman person posed by
the scripted session's motion phase, elbows and shoulders moving), its joints jittered by 3 mm as
a Kinect's are; orientations follow Kinect's convention (+Y along the bone ending at the joint,
of the jittered positions, as a Kinect computes them; zero quaternions on the leaves); a few
joints are inferred (state 1) in frames 40-59. Run once;
the file is committed (the codec test keeps a digest of its payloads, so it must not change)::

    .venv/bin/python scripts/make-skeleton-fixture.py      # a few seconds

Arrays: ``stamp_ns`` (n,) int64; ``position_m`` (n, 25, 3) float32 metres, Kinect camera space;
``orientation_xyzw`` (n, 25, 4) float32; ``tracking_state`` (n, 25) uint8.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT)]


from bodycast.rotations import qmul, quat_to_mat, shortest_arc  # noqa: E402
from bodycast.skeleton import LEAVES, PARENTS  # noqa: E402
from services.sensor.synthetic import imperfections as imp  # noqa: E402
from services.sensor.synthetic.rig import quats_xyzw  # noqa: E402
from services.sensor.synthetic.session import SyntheticSource  # noqa: E402

N_FRAMES, FPS, T0_S = 120, 30.0, 10.5  # the motion phase starts at 9 s
START_NS = 1_700_000_000_000_001_000  # off the 10 us grid: stamps in us from the first frame


def main() -> None:
    src = SyntheticSource("default", imperfections=False, color=False)
    rng = np.random.default_rng(25)
    pos, quat, state, stamps = [], [], [], []
    for k in range(N_FRAMES):
        placed, _, _ = src.state(T0_S + k / FPS)
        p = imp.jitter(placed.joints, rng).astype(np.float32)
        q = quats_xyzw(placed.joint_rot).astype(np.float64)
        P = p.astype(np.float64)
        for j in range(25):  # +Y onto the jittered bone (the root's: SpineBase -> SpineMid)
            if j not in LEAVES:
                bone = P[1] - P[0] if PARENTS[j] < 0 else P[j] - P[PARENTS[j]]
                q[j] = qmul(shortest_arc(quat_to_mat(q[j])[:, 1], bone), q[j])
        pos.append(p)
        quat.append(q.astype(np.float32))
        st = np.full(25, 2, np.uint8)
        if 40 <= k < 60:
            st[[7, 11, 21]] = 1  # hands inferred for a while
        state.append(st)
        stamps.append(START_NS + int(round(k * 1e9 / FPS)) // 1000 * 1000)
    out = ROOT / "tests" / "recordings" / "synthetic-skeleton.npz"
    np.savez_compressed(out, stamp_ns=np.array(stamps, np.int64), position_m=np.stack(pos),
                        orientation_xyzw=np.stack(quat), tracking_state=np.stack(state))
    print(f"{out}: {N_FRAMES} frames, {out.stat().st_size} bytes")


if __name__ == "__main__":
    main()
