"""``rg-recorder`` / ``python -m rg_recorder``: record ``rg/<hand>/**`` into Rerun."""

from __future__ import annotations

import argparse
import logging
import os
import sys

from rg_common.objects import OBJECT_NAMES
from rg_common.runtime import ServiceNode, run_service, service_arg_parser

from .app import STOP_DRAIN_S, Recorder
from .core import Mapper
from .scene import blueprint
from .writer import DEFAULT_APPLICATION_ID, DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, RerunWriter, SinkOptions, open_recording

SERVICE = "recorder"
log = logging.getLogger("rg.recorder")


def build_parser() -> argparse.ArgumentParser:
    p = service_arg_parser(SERVICE, "Subscribe to rg/<hand>/** and log every stream into Rerun (.rrd file and/or viewer).")
    g = p.add_argument_group("rerun")
    g.add_argument("--out", default="recording.rrd", metavar="FILE.rrd",
                   help="write the recording to this file (default: %(default)s; '' for no file)")
    g.add_argument("--footer", action="store_true",
                   help="write Rerun's RRD footer (chunk manifest) at close; costs memory growing with the "
                        "recording's length (default: none; add it later with `rerun rrd optimize`)")
    g.add_argument("--spawn", action="store_true", help="spawn a native Rerun viewer and stream to it")
    g.add_argument("--connect-viewer", default=None, metavar="URL",
                   help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    g.add_argument("--serve-web", action="store_true", help="serve the data over gRPC and host a web viewer")
    g.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT, help="gRPC port for --serve-web (default: %(default)s)")
    g.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT, help="HTTP port of the web viewer (default: %(default)s)")
    g.add_argument("--open-browser", action="store_true", help="with --serve-web, open the browser")
    g.add_argument("--application-id", default=DEFAULT_APPLICATION_ID, help="Rerun application id (default: %(default)s)")
    g.add_argument("--recording-id", default=None,
                   help="Rerun recording id; give the same one to other loggers to share one recording (default: random)")
    g.add_argument("--object", default=None, choices=OBJECT_NAMES,
                   help="object whose box is drawn at poses that do not name one (default: the cube's size)")
    p.add_argument("--stop-drain-s", type=float, default=STOP_DRAIN_S,
                   help="at stop, write queued samples for at most this long (default: %(default)s)")
    return p


def sink_options(args: argparse.Namespace) -> SinkOptions:
    return SinkOptions(out=args.out or None, spawn=args.spawn, connect_viewer=args.connect_viewer, serve_web=args.serve_web,
                       grpc_port=args.grpc_port, web_port=args.web_port, open_browser=args.open_browser, write_footer=args.footer)


def run(node: ServiceNode, args: argparse.Namespace) -> None:
    """Body of the service: record until the node is asked to stop, then close the .rrd."""
    assert node.session is not None
    rec = open_recording(args.application_id, args.recording_id, sink_options(args), blueprint(node.hand))
    writer = RerunWriter(rec)
    recorder = Recorder(node.session, node.hand, writer, Mapper(node.hand, args.object))
    try:
        recorder.start()
        if args.out:
            log.info("writing %s", os.path.abspath(args.out))
        node.announce()
        node.wait()
    finally:
        try:
            recorder.stop(args.stop_drain_s)
        finally:
            writer.close()
    if args.out:
        log.info("closed %s (%d bytes)", args.out, os.path.getsize(args.out) if os.path.exists(args.out) else 0)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out:
        parent = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(parent):
            print(f"rg-recorder: directory of --out does not exist: {parent}", file=sys.stderr)
            return 2
    elif not (args.spawn or args.connect_viewer or args.serve_web):
        print("rg-recorder: nothing to record to: give --out, --spawn, --connect-viewer or --serve-web", file=sys.stderr)
        return 2
    return run_service(SERVICE, args, lambda node: run(node, args))


if __name__ == "__main__":
    raise SystemExit(main())
