"""The ``bodycast`` command: one subcommand per service and tool, imported only when used.

Each subcommand module has ``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

import zmq

# name -> (module, one-line description). Services keep one name everywhere (folder, command, compose).
COMMANDS = {
    "sensor": ("services.sensor.main", "publish Kinect-v2-style streams: synthetic person, skeleton files, Azure Kinect recordings"),
    "segmenter": ("services.segmenter.main", "build masks and textured meshes per frame; pick the front and back scan views"),
    "rigger": ("services.rigger.main", "turn the front and back views into one closed, textured, skinned body model"),
    "streamer": ("services.streamer.main", "send the body model once and a compact skeleton stream to receivers"),
    "relay": ("services.streamer.relay", "fan the streamer's topics out to many receivers (XPUB/XSUB proxy, chains across hosts)"),
    "viewer": ("services.viewer.main", "animate the received body in a 3D room, on a desktop or headless to video"),
    "capture": ("services.segmenter.capture", "select the current frame as the front or back scan view (front|back|reset)"),
    "export": ("services.rigger.export", "write the current body model as glTF 2.0 (.glb) or a bind-pose .ply"),
    "record": ("bodycast.record", "record topics from a running system into an MCAP file"),
    "replay": ("bodycast.replay", "republish an MCAP recording with its recorded timing"),
    "info": ("bodycast.info", "summarise an MCAP recording: per-topic messages, bytes, rate, duration"),
    "topic": ("bodycast.taps", "inspect live topics: list, hz, bw, echo (sizes are serialized bytes on the socket)"),
    "tap": ("bodycast.prom", "export per-topic counters, drops and latency as Prometheus metrics"),
    "health": ("bodycast.cli.health", "ask a running service for its health (exit 0 when healthy)"),
    "config": ("bodycast.cli.config", "print a service's settings (environment variables and flags) as a table"),
    "keys": ("bodycast.keys", "generate CURVE key pairs for encrypted streaming"),
    "bench": ("bodycast.cli.bench", "benchmarks: skeleton codec, end-to-end latency, fan-out"),
}


def _usage() -> str:
    w = max(map(len, COMMANDS))
    lines = ["usage: bodycast COMMAND [options]   (bodycast COMMAND --help for a command's options)", "",
             "Scan a body once with an RGB-D camera, then stream only skeleton frames to animate it elsewhere.",
             "", "commands:"]
    lines += [f"  {n.ljust(w)}  {d}" for n, (_, d) in COMMANDS.items()]
    return "\n".join(lines)


def build_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    modname, desc = COMMANDS[name]
    mod = importlib.import_module(modname)
    p = argparse.ArgumentParser(prog=f"bodycast {name}", description=getattr(mod, "DESCRIPTION", desc),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    mod.add_arguments(p)
    return p, mod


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
    parser, mod = build_parser(name)
    args = parser.parse_args(argv[1:])
    try:
        return int(mod.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except zmq.ZMQError as e:  # a port in use, a bad endpoint: one clear line, never a traceback
        print(f"bodycast {name}: {e} (another bodycast process on these ports? see BODYCAST_PORT_OFFSET)",
              file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
