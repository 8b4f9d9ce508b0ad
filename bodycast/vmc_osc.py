"""The VMC protocol's OSC messages (python-osc): one bundle per frame out, datagrams in.

What bodycast sends per frame, one OSC bundle (timetag "immediately"), UDP, as a performer does
(https://protocol.vmc.info, "Marionette" spec)::

    /VMC/Ext/Root/Pos  s"root" f px py pz  f qx qy qz qw     root transform, Unity axes, metres
    /VMC/Ext/Bone/Pos  s<bone> f px py pz  f qx qy qz qw     per bone of bodycast.vmc.BONES: local
                                                             position and rotation (HumanBodyBones names)
    /VMC/Ext/OK        i loaded i calibration i mode i tracking   1, 3 (calibrated), 0 (normal), 1|0
    /VMC/Ext/T         f seconds                             the sender's relative time

Floats are OSC float32 (positions to ~0.1 um at a few metres; quaternions to ~1e-7). A bundle of
22 bones is ~1.7 kB, one datagram.

What bodycast reads (:class:`Reader`): the same messages from any performer, bundled or not, in
any number of datagrams per frame; a frame ends at ``/VMC/Ext/T`` (performers send it once per
frame) or, from a performer that never sends it, when the caller decides (:meth:`Reader.take`).
Other VMC addresses (blend shapes, trackers, cameras...) and bones bodycast does not use (fingers,
eyes, jaw) are ignored, not dropped. Bad input never raises: a datagram that is not OSC, a bone
message with the wrong arguments, a value that is not finite or a quaternion of length zero is
counted under a reason (:data:`REASONS`) and the rest of the datagram is still read.
"""
from __future__ import annotations

import math

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_packet import OscPacket

from .vmc import BONES, VmcPose

ROOT_POS, BONE_POS, OK, TIME = "/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos", "/VMC/Ext/OK", "/VMC/Ext/T"
#: Reasons a datagram or message is refused (drop-counter keys).
REASONS = ("bad_packet", "bad_arguments", "not_finite", "out_of_range", "bad_quaternion")
#: Largest position component accepted, metres (larger: a broken sender, refused as out_of_range).
MAX_POSITION_M = 1000.0
_KNOWN = frozenset(BONES)


def _msg(address: str, *args: tuple[object, str]):
    b = OscMessageBuilder(address)
    for v, t in args:
        b.add_arg(v, t)
    return b.build()


def _transform(address: str, name: str, p, q):
    return _msg(address, (name, "s"), *((float(v), "f") for v in (*p, *q)))


def bundle(pose: VmcPose, t_s: float, tracking: bool = True) -> bytes:
    """One frame as an OSC bundle datagram (layout in the module docstring). ``t_s``: seconds
    since the sender started; ``tracking``: the OK message's tracking status."""
    b = OscBundleBuilder(IMMEDIATELY)
    b.add_content(_transform(ROOT_POS, "root", pose.root_position, pose.root_rotation))
    for name, (p, q) in pose.bones.items():
        b.add_content(_transform(BONE_POS, name, p, q))
    b.add_content(_msg(OK, (1, "i"), (3, "i"), (0, "i"), (1 if tracking else 0, "i")))
    b.add_content(_msg(TIME, (float(t_s), "f")))
    return b.build().dgram


def status_bundle(t_s: float) -> bytes:
    """A bundle with only ``/VMC/Ext/OK`` (tracking 0) and ``/VMC/Ext/T``: no body is tracked."""
    b = OscBundleBuilder(IMMEDIATELY)
    b.add_content(_msg(OK, (1, "i"), (3, "i"), (0, "i"), (0, "i")))
    b.add_content(_msg(TIME, (float(t_s), "f")))
    return b.build().dgram


class Reader:
    """Folds VMC datagrams into the current pose. Not thread-safe.

    ``drop(reason, detail)`` is called for each refusal (a service passes its drop counter's).
    After :meth:`feed`, ``frame_ended`` tells whether a ``/VMC/Ext/T`` arrived since the last
    :meth:`take`; ``pending`` whether any root or bone arrived since then.
    """

    def __init__(self, drop):
        self._drop = drop
        self.root_position = np.zeros(3)
        self.root_rotation = np.array([0.0, 0.0, 0.0, 1.0])
        self.bones: dict = {}
        self.pending = False
        self.frame_ended = False
        self.loaded = True  # /VMC/Ext/OK's first argument, when sent
        self.time_s: float | None = None
        self.datagrams = 0
        self.messages = 0
        self.ignored = 0  # well-formed messages bodycast does not use

    def feed(self, dgram: bytes) -> None:
        """Read one UDP datagram (an OSC message or bundle)."""
        self.datagrams += 1
        try:
            msgs = [m.message for m in OscPacket(dgram).messages]
        except Exception as e:  # python-osc raises several kinds on malformed input
            self._drop("bad_packet", f"{len(dgram)} bytes: {type(e).__name__}: {e}"[:200])
            return
        for m in msgs:
            self.messages += 1
            try:
                self._message(m.address, list(m.params))
            except (TypeError, ValueError, IndexError) as e:
                self._drop("bad_arguments", f"{m.address}: {e}"[:200])

    def _message(self, address: str, args: list) -> None:
        if address in (BONE_POS, ROOT_POS):
            if len(args) < 8 or not isinstance(args[0], str) or not all(isinstance(a, (int, float)) for a in args[1:8]):
                self._drop("bad_arguments", f"{address}: expected s f f f f f f f, got "
                           f"{' '.join(type(a).__name__ for a in args)[:120]}")
                return
            name, vals = args[0], [float(a) for a in args[1:8]]
            if address == BONE_POS and name not in _KNOWN:
                self.ignored += 1
                return
            if not all(math.isfinite(v) for v in vals):
                self._drop("not_finite", f"{address} {name[:40]}")
                return
            p, q = np.array(vals[:3]), np.array(vals[3:])
            if np.abs(p).max() > MAX_POSITION_M:
                self._drop("out_of_range", f"{address} {name[:40]}: position {p.tolist()}")
                return
            n = float(np.linalg.norm(q))
            if n < 1e-6:
                self._drop("bad_quaternion", f"{address} {name[:40]}: zero quaternion")
                return
            q = q / n
            if address == ROOT_POS:
                self.root_position, self.root_rotation = p, q
            else:
                self.bones[name] = (p, q)
            self.pending = True
        elif address == TIME:
            if args and isinstance(args[0], (int, float)) and math.isfinite(float(args[0])):
                self.time_s = float(args[0])
            self.frame_ended = True
        elif address == OK:
            if args and isinstance(args[0], int):
                self.loaded = bool(args[0])
        else:
            self.ignored += 1

    def take(self) -> VmcPose:
        """The pose as it stands now (bones not sent yet keep their rest); clears the frame flags."""
        self.pending = self.frame_ended = False
        return VmcPose(self.root_position.copy(), self.root_rotation.copy(), dict(self.bones))
