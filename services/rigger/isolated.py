"""The build in a worker process of its own, so a native crash in it never takes the rigger down.

open3d (screened Poisson, RaycastingScene) has been seen to die by a general protection fault on
some captures; in a thread that kills the whole service. :class:`IsolatedBuilder` starts one
worker process (``spawn``: a fresh interpreter, so nothing of the parent's zmq threads is
inherited) that imports the build once and then builds one capture at a time, talking over a
``multiprocessing.Pipe``: the capture's field map (pickled numpy arrays) in, ``(BodyModel,
Report)`` out. Only a Pipe: no ``Queue``/``Lock``, so no POSIX semaphore in /dev/shm (the
containers run read-only with /tmp as tmpfs).

A worker that dies during a build (a signal, or any exit) raises :class:`WorkerCrashed` from
:meth:`IsolatedBuilder.build` (``reason = "build_crashed"``, the detail names the signal or exit
code) after a new worker is started, so the next capture builds. A Python exception in the
worker comes back as the same kind of refusal: a :class:`CaptureError` with its reason and
detail, anything else as :class:`WorkerError` (``"TypeName: message"`` and the worker's
traceback).

:meth:`build` blocks (run it on the rigger's ``LatestWins`` thread); :meth:`close` may be called
from another thread and ends a running build too.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import signal
import threading
import traceback

from .errors import CaptureError

log = logging.getLogger("rigger")


class WorkerCrashed(CaptureError):
    """The worker process died during a build (``reason`` ``build_crashed``)."""

    def __init__(self, detail: str):
        super().__init__("build_crashed", detail)


class WorkerError(Exception):
    """An unexpected Python exception in the worker; ``str(e)`` is ``"TypeName: message"``,
    ``remote_traceback`` the worker's formatted traceback."""

    def __init__(self, message: str, remote_traceback: str = ""):
        super().__init__(message)
        self.remote_traceback = remote_traceback


def describe_exit(code: int | None) -> str:
    """One line for a dead process's ``exitcode`` (negative: killed by that signal)."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def _serve(conn, params) -> None:
    """The worker's loop: ``fields`` in, ``("ok", model, report)``, ``("refused", reason,
    detail)`` or ``("error", message, traceback)`` out; ``None`` or a closed pipe ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the rigger decides
    from .build import build_model  # the heavy imports (open3d, scipy), once per worker
    if params.method == "template":  # read the template now, not on the first capture's clock
        from bodycast import template_body
        try:
            template_body.load()
        except template_body.TemplateMissing:  # each capture is refused with it (the rigger logged it)
            pass
    conn.send(("ready",))
    while True:
        try:
            fields = conn.recv()
        except (EOFError, OSError):  # the rigger is gone: no orphan
            return
        if fields is None:
            return
        try:
            out = ("ok", *build_model(fields, params))
        except CaptureError as e:  # ReasonError does not unpickle its (reason, detail): send them
            out = ("refused", e.reason, e.detail)
        except Exception as e:
            out = ("error", f"{type(e).__name__}: {e}", traceback.format_exc())
        try:
            conn.send(out)
        except (BrokenPipeError, OSError):
            return


class IsolatedBuilder:
    """``build(fields)`` = ``build.build_model(fields, params)`` in a worker process.

    ``pid``: the current worker's pid; ``restarts``: workers started after the first one
    (each after a crash); ``last_crash``: the detail of the newest crash, or None.
    """

    def __init__(self, params, context: str = "spawn"):
        self.params = params
        self._ctx = mp.get_context(context)
        self._lock = threading.Lock()  # start/close vs the build thread (a thread lock, no semaphore)
        self._closed = False
        self.restarts = 0
        self.last_crash: str | None = None
        self._proc = self._conn = None
        self._start()

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def _start(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_serve, args=(child, self.params), name="rigger-build-worker", daemon=True)
        proc.start()
        child.close()  # only the worker holds its end: its death is EOF here
        self._proc, self._conn, self._ready = proc, parent, False

    def build(self, fields: dict):
        """(BodyModel, Report) for one scan.capture field map; raises CaptureError (its reason),
        WorkerCrashed (build_crashed) or WorkerError."""
        with self._lock:
            if self._closed:
                raise RuntimeError("builder closed")
            proc, conn = self._proc, self._conn
        try:
            if not self._ready:
                if conn.recv()[0] != "ready":  # imports done (or the worker died while importing)
                    raise EOFError
                self._ready = True
            conn.send(fields)
            out = conn.recv()
        except (EOFError, OSError):
            return self._crashed(proc)
        if out[0] == "ok":
            return out[1], out[2]
        if out[0] == "refused":
            raise CaptureError(out[1], out[2])
        raise WorkerError(out[1], out[2])

    def _crashed(self, proc):
        proc.join(5)
        detail = f"build worker (pid {proc.pid}) {describe_exit(proc.exitcode)} during the build"
        with self._lock:
            if self._closed:  # close() ended it: nothing to restart
                raise WorkerCrashed(detail + " (rigger stopping)")
            self._conn.close()
            self.last_crash = detail
            self.restarts += 1
            self._start()
        raise WorkerCrashed(detail)

    def close(self, timeout_s: float = 5.0) -> None:
        """End the worker (a running build is abandoned) and wait for it: no orphan."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            proc, conn = self._proc, self._conn
        proc.terminate()  # SIGTERM; its default action ends it even inside native code
        proc.join(timeout_s)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout_s)
        # the pipe stays open: the build thread may be reading it (it sees EOF now); GC closes it
