"""The streamer's work, without sockets: scan.body -> net.scan fields, sensor.bodies -> net.skeleton
payloads (bodycast.scancodec, bodycast.skelcodec).

The scan is encoded on a worker thread (:class:`ScanWorker`) so a new body model never stalls
the skeleton stream; the newest model wins when several arrive while one is being encoded.
"""
from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor

from bodycast import scancodec, skelcodec
from bodycast.log import event
from bodycast.model import BodyModel

log = logging.getLogger("streamer")


def scan_fields(body_model_fields: dict, raw_bytes: int, quality: int = scancodec.DEFAULT_QUALITY,
                texture_format: str = "jpeg", max_bytes: int = scancodec.DEFAULT_MAX_BYTES) -> dict:
    """scan.body field map -> net.scan field map (scan_id, codec, payload, raw_bytes)."""
    model = BodyModel.from_msg(body_model_fields)
    name, payload = scancodec.encode(model, quality=quality, texture_format=texture_format, max_bytes=max_bytes)
    return {"scan_id": int(model.scan_id), "codec": name, "payload": payload, "raw_bytes": int(raw_bytes)}


class ScanWorker:
    """Encodes body models off the main thread. :meth:`submit` a scan.body field map, then call
    :meth:`ready` from the loop: it returns finished net.scan field maps (newest scan only)."""

    def __init__(self, **encode_kw):
        self.kw = encode_kw
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scan-encode")
        self._lock = threading.Lock()
        self._pending: tuple | None = None  # (fields, raw_bytes) waiting for the worker
        self._job: Future | None = None
        self._job_scan: int | None = None
        self.encoded = 0
        self.failed = 0
        self.last_encode_s = None

    @property
    def busy(self) -> bool:
        return self._job is not None or self._pending is not None

    def submit(self, fields: dict, raw_bytes: int) -> None:
        self._pending = (fields, raw_bytes)
        self._start()

    def _start(self):
        if self._job is None and self._pending is not None:
            fields, raw = self._pending
            self._pending = None
            self._job_scan = fields.get("scan_id")
            self._job = self._pool.submit(self._encode, fields, raw)

    def _encode(self, fields, raw):
        t0 = time.perf_counter()
        out = scan_fields(fields, raw, **self.kw)
        return out, time.perf_counter() - t0

    def ready(self) -> list[dict]:
        out = []
        if self._job is not None and self._job.done():
            job, self._job = self._job, None
            try:
                fields, dt = job.result()
                self.encoded += 1
                self.last_encode_s = dt
                if self._pending is None:  # a newer scan is waiting: skip publishing this one
                    out.append(fields)
                event(log, logging.INFO, "scan encoded", scan_id=fields["scan_id"], codec=fields["codec"],
                      bytes=len(fields["payload"]), raw_bytes=fields["raw_bytes"], encode_s=round(dt, 3))
            except Exception as e:
                self.failed += 1
                event(log, logging.ERROR, "scan encoding failed", scan_id=self._job_scan,
                      error=f"{type(e).__name__}: {e}")
            self._start()
        return out

    def close(self):
        self._pool.shutdown(wait=False, cancel_futures=True)


class SkeletonStream:
    """sensor.bodies field maps -> net.skeleton payloads (one per body, plus 'gone' frames)."""

    def __init__(self, keyframe_interval: int = 30, position_step_m: float = 0.002, rotation_step_deg: float = 1.0):
        self.encoder = skelcodec.Encoder(keyframe_interval, position_step_m, rotation_step_deg)
        self.frames = 0
        self.bytes = 0
        self.errors = 0

    def payloads(self, bodies_fields: dict, stamp_ns: int) -> list[bytes]:
        bodies = bodies_fields.get("bodies") or []
        try:
            out = self.encoder.encode_all(bodies, stamp_ns)
        except ValueError as e:
            self.errors += 1
            self.encoder.force_keyframe()
            event(log, logging.WARNING, "skeleton frame not encodable", error=str(e))
            return []
        self.frames += len(out)
        self.bytes += sum(map(len, out))
        return out

    def status(self) -> dict:
        return {"skeleton_payloads": self.frames,
                "skeleton_bytes_mean": round(self.bytes / self.frames, 2) if self.frames else None,
                "skeleton_encode_errors": self.errors}
