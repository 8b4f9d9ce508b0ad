"""Structured logs: one JSON object per line on stderr (ts, level, service, msg, extra keys)."""
from __future__ import annotations

import json
import logging
import os
import sys
import time

_SERVICE = "bodycast"


class JsonFormatter(logging.Formatter):
    def format(self, r: logging.LogRecord) -> str:
        d = {"ts": round(time.time(), 3), "level": r.levelname.lower(), "service": _SERVICE,
             "logger": r.name, "msg": r.getMessage()}
        d.update(getattr(r, "fields", {}))
        if r.exc_info:
            d["exc"] = self.formatException(r.exc_info)
        return json.dumps(d, default=str)


def setup(service: str, level: str | None = None) -> logging.Logger:
    """Configure the root logger for a process; BODYCAST_LOG_LEVEL sets the level (info)."""
    global _SERVICE
    _SERVICE = service
    h = logging.StreamHandler(sys.stderr)
    h.setFormatter(JsonFormatter())
    root = logging.getLogger()
    root.handlers[:] = [h]
    root.setLevel((level or os.environ.get("BODYCAST_LOG_LEVEL", "info")).upper())
    return logging.getLogger(service)


def event(logger: logging.Logger, level: int, msg: str, **fields) -> None:
    """Log ``msg`` with structured ``fields`` (JSON keys in the output)."""
    logger.log(level, msg, extra={"fields": fields})
