"""The ``bodycast`` command: one subcommand per service and tool, imported only when used.

Each subcommand module has ``add_arguments(parser)`` and ``run(args) -> int``. The CLI knows the
services and the benchmarks only by module name (:data:`COMMANDS`), so the floor (``bodycast``)
never imports what sits above it.

Bad input gets one line on stderr and exit status 2, whatever the command: usage errors
(:class:`bodycast.arguments.Parser`), and from a command's run ``OSError`` (a missing or unreadable
file), ``ValueError`` and its subclasses (malformed input; :class:`bodycast.errors.ReasonError`,
the sensor's ``SourceError``), ``zmq.ZMQError`` (a port in use, a bad endpoint) and a
``SystemExit`` carrying a message. ``BODYCAST_DEBUG=1`` re-raises them instead (a traceback for
developers).
"""
from __future__ import annotations

import os
import sys

import zmq

from bodycast.arguments import Parser, command

# name -> (module, one-line description). Services keep one name everywhere (folder, command, compose).
COMMANDS = {
    "sensor": ("services.sensor.main", "publish Kinect-v2-style streams: synthetic person, skeleton files, recordings, live RGB-D cameras"),
    "pose": ("services.pose.main", "a 25-joint Kinect skeleton (sensor.bodies, sensor.body_index) from any RGB-D camera's colour and depth"),
    "segmenter": ("services.segmenter.main", "build masks and textured meshes per frame; pick the front and back scan views"),
    "rigger": ("services.rigger.main", "turn the front and back views into one closed, textured, skinned body model"),
    "streamer": ("services.streamer.main", "send the body model once and a compact skeleton stream to receivers"),
    "relay": ("services.relay.main", "fan the streamer's topics out to many receivers (XPUB/XSUB proxy, chains across hosts)"),
    "viewer": ("services.viewer.main", "animate the received body in a 3D room, on a desktop or headless to video"),
    "vmc": ("services.vmc.main", "VMC protocol (OSC/UDP) out to VRM avatar apps (--send HOST:PORT) or in from a VMC performer (--receive PORT)"),
    "capture": ("services.segmenter.capture_client", "select the current frame as the front or back scan view (front|back|reset)"),
    "export": ("services.rigger.export", "write the current body model as glTF 2.0 (.glb) or a bind-pose .ply"),
    "record": ("bodycast.record", "record topics from a running system into an MCAP file"),
    "replay": ("bodycast.replay", "republish an MCAP recording with its recorded timing"),
    "info": ("bodycast.info", "summarise an MCAP recording: per-topic messages, bytes, rate, duration"),
    "topic": ("bodycast.topic", "inspect live topics: list, hz, bw, echo (sizes are serialized bytes on the socket)"),
    "tap": ("bodycast.tap", "watch a running system: Prometheus metrics, a Foxglove WebSocket server, a Rerun stream"),
    "convert": ("bodycast.convert", "convert a recording for Foxglove (MCAP of Foxglove schemas) or Rerun (.rrd)"),
    "health": ("bodycast.cli.health", "ask a running service for its health (exit 0 when healthy)"),
    "config": ("bodycast.cli.config", "print a service's settings (environment variables and flags) as a table"),
    "keys": ("bodycast.curve", "generate CURVE key pairs for encrypted streaming"),
    "bench": ("benchmarks", "benchmarks: codecs, end-to-end latency, fan-out, per-service speed, the report"),
}


#: What runs in the device-and-pose environment (.venv-device, numpy < 2: the camera SDKs and the
#: pose model are built against numpy 1.x), with the module that tells it is here: a command, or
#: ``sensor --source NAME`` (services/sensor/sources.py DEVICE_SOURCES; a test keeps them equal).
DEVICE_COMMANDS = {"pose": "mediapipe"}
DEVICE_SOURCES = {"k4a": "pyk4a", "realsense": "pyrealsense2", "kinect2": "pykinect2"}
DEVICE_ENV = ".venv-device"
_REEXECED = "BODYCAST_DEVICE_ENV"  # set on the re-executed process: never switch twice


def _flag_value(argv: list[str], flag: str) -> str | None:
    for i, a in enumerate(argv):
        if a == flag and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith(flag + "="):
            return a.split("=", 1)[1]
    return None


def device_module(argv: list[str], env=None) -> str | None:
    """The device-environment module ``bodycast ARGV`` needs, or None (the main environment does)."""
    env = os.environ if env is None else env
    if not argv:
        return None
    if argv[0] in DEVICE_COMMANDS:
        return DEVICE_COMMANDS[argv[0]]
    if argv[0] == "sensor":
        src = _flag_value(argv[1:], "--source") or env.get("BODYCAST_SENSOR_SOURCE") or "synthetic"
        return DEVICE_SOURCES.get(src)
    return None


def device_reexec(argv: list[str], env=None, root: str | None = None, have=None) -> list[str] | str | None:
    """How to run ``bodycast ARGV``: None here; a command line (``[python, "-m", "bodycast.cli",
    *argv]``) to re-execute in the device environment when this interpreter lacks the module it
    needs; or a one-line message when that environment is missing (``k4a`` playback goes on
    here then: it falls back to the PyAV reader). ``have(module) -> bool`` (tests)."""
    import importlib.util
    from pathlib import Path

    env = os.environ if env is None else env
    mod = device_module(argv, env)
    if mod is None or env.get(_REEXECED) == "1":
        return None
    have = have or (lambda m: importlib.util.find_spec(m) is not None)
    if have(mod):
        return None
    root = Path(root) if root else Path(__file__).resolve().parents[2]
    py = root / DEVICE_ENV / "bin" / "python"
    if py.exists():
        return [str(py), "-m", "bodycast.cli", *argv]
    if argv[0] == "sensor" and mod == "pyk4a" and (_flag_value(argv[1:], "--input") or env.get("BODYCAST_SENSOR_INPUT")):
        return None
    what = f"bodycast {argv[0]}" + (f" --source {_flag_value(argv[1:], '--source') or env.get('BODYCAST_SENSOR_SOURCE')}"
                                    if argv[0] == "sensor" else "")
    return f"{what} needs the device environment {root / DEVICE_ENV} ({mod}, numpy < 2): run scripts/setup.sh"


def _usage() -> str:
    w = max(map(len, COMMANDS))
    lines = ["usage: bodycast COMMAND [options]   (bodycast COMMAND --help for a command's options)", "",
             "Scan a body once with an RGB-D camera, then stream only skeleton frames to animate it elsewhere.",
             "", "commands:"]
    lines += [f"  {n.ljust(w)}  {d}" for n, (_, d) in COMMANDS.items()]
    return "\n".join(lines)


def build_parser(name: str) -> tuple[Parser, object]:
    """(the parser of ``bodycast NAME``, the command's module)."""
    return command(f"bodycast {name}", *COMMANDS[name])


def _prog(name: str, args) -> str:
    """Who reports an error: ``bodycast NAME``, or the sub-command a command ran (``args._prog``,
    set by dispatchers such as ``bodycast bench``)."""
    return getattr(args, "_prog", None) or f"bodycast {name}"


def _one_line(e: BaseException) -> str:
    """The error's message on one line (its class name when it has none)."""
    return " ".join(str(e).split()) or type(e).__name__


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] in ("-V", "--version"):
        from bodycast import __version__
        print(f"bodycast {__version__}")
        return 0
    name = argv[0]
    if name not in COMMANDS:
        print(f"bodycast: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    if not any(a in ("-h", "--help") for a in argv[1:]):
        target = device_reexec(argv)
        if isinstance(target, str):
            print(target, file=sys.stderr)
            return 2
        if target is not None:  # the camera SDKs and the pose model live in .venv-device
            sys.stdout.flush()
            os.execve(target[0], target, {**os.environ, _REEXECED: "1"})
    debug = os.environ.get("BODYCAST_DEBUG", "") == "1"
    args = None
    try:
        parser, mod = build_parser(name)
        args = parser.parse_args(argv[1:])
        return int(mod.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.: not an error (before OSError: it is one)
        return 0
    except (zmq.ZMQError, OSError, ValueError) as e:  # bad input: a file, a value, a port: one line
        if debug:
            raise
        hint = " (another bodycast process on these ports? see BODYCAST_PORT_OFFSET)" if isinstance(e, zmq.ZMQError) else ""
        print(f"{_prog(name, args)}: {_one_line(e)}{hint}", file=sys.stderr)
        return 2
    except SystemExit as e:
        if not isinstance(e.code, str) or debug:  # exit(n) and argparse's exits pass through
            raise
        msg = _one_line(e)  # a refusal message; services name themselves ("bodycast viewer: ...")
        print(msg if msg.startswith("bodycast ") else f"{_prog(name, args)}: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
