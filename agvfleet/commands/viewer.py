"""``agvfleet viewer``: the fleet in the Rerun viewer, native where a display exists, else web.

    agvfleet viewer printing-factory             # a running fleet, live over zenoh
    agvfleet viewer --connect tcp/127.0.0.1:7448 --save live.rrd --duration 10m
    agvfleet viewer --rrd run.rrd                # open a recording
    agvfleet viewer --rrd run.rrd --web          # serve it on 127.0.0.1 and print the URL
    agvfleet viewer --demo [--save d.rrd]        # synthetic frames (no simulator, no zenoh)

Live (the default): :class:`fleet.viewer.bridge.FleetBridge` subscribes to the site's
fleet and its frames go to a viewer started here. ``--save FILE`` writes them to an .rrd
file instead, with no viewer (``--web`` or ``--native`` as well: both). The stream ends
on Ctrl-C (or SIGTERM), after ``--duration`` site seconds, or when a simulated world's run
is over; a viewer started here stays open until it is closed.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg
from agvfleet.commands.options import add_connection_arguments, site_argument
from fleet.runtime.process import node_session
from fleet.site import load_site
from fleet.telemetry.frames import SiteView, TelemetryFrame
from fleet.transport import configure_process_logging
from fleet.viewer.bridge import BridgeConfig, FleetBridge
from fleet.viewer.entities import recording_id_for
from fleet.viewer.errors import TelemetryError
from fleet.viewer.rerun_log import FleetRecorder, RecorderConfig
from fleet.viewer.rerun_viewer import has_display, open_live_viewer, serve_web, spawn_native
from fleet.viewer.synthetic import synthetic_frames, synthetic_site

__all__ = ["register", "run", "run_live"]

log = logging.getLogger("agvfleet.commands.viewer")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``viewer`` sub-command."""
    p = sub.add_parser(
        "viewer",
        description="Show a running fleet live (over zenoh), a recording, or a synthetic demo "
                    "in the Rerun viewer: the native viewer where a display exists, otherwise "
                    "the web viewer served on 127.0.0.1 only, with its URL printed; or save "
                    "the live stream to an .rrd file.")
    site_argument(p)
    p.add_argument("--rrd", type=Path, metavar="FILE", help="open this recording instead")
    p.add_argument("--demo", action="store_true",
                   help="stream synthetic frames instead (20 AGVs, no simulator, no zenoh)")
    p.add_argument("--save", type=Path, metavar="FILE.rrd",
                   help="write the live stream to this file (no viewer unless --web or "
                        "--native is given too)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--web", action="store_true",
                       help="serve the web viewer even with a display")
    where.add_argument("--native", action="store_true", help="the native viewer (needs a display)")
    p.add_argument("--port", type=int, default=None, help="viewer gRPC port (default: a free one)")
    p.add_argument("--web-port", type=int, default=None,
                   help="web viewer HTTP port (default: a free one)")
    p.add_argument("--clock", choices=("auto", "sim", "wall"), default="auto",
                   help="live: frames on the simulated world's clock, or every --period of "
                        "wall time (a real site); auto: the world's if one answers")
    p.add_argument("--period", type=duration_arg, default="100ms", metavar="TIME",
                   help="live, wall clock: time between frames")
    p.add_argument("--duration", type=duration_arg, default=None, metavar="TIME",
                   help="live: stop after this much site time, e.g. 10m (default: until "
                        "stopped or the simulated run is over)")
    p.add_argument("--manufacturer", default=None,
                   help="live: only the AGVs of this manufacturer (default: any)")
    add_connection_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Open ``--rrd``, stream ``--demo``, or bridge the live fleet."""
    if args.native and not has_display():
        raise UserError("--native needs a display (DISPLAY or WAYLAND_DISPLAY); try --web")
    web = args.web or not (args.native or has_display())
    if args.rrd is not None:
        if args.demo or args.save is not None:
            raise UserError("--rrd opens a recording: --demo and --save are for live streams")
        return _open_file(args.rrd, web=web, port=args.port, web_port=args.web_port)
    show = args.save is None or args.web or args.native
    if args.save is not None and not args.save.resolve().parent.is_dir():
        raise UserError(f"--save {args.save}: its directory does not exist")
    if args.demo:
        site = synthetic_site()
        items: Iterable[SiteView | TelemetryFrame] = [site, *synthetic_frames(site, ticks=600)]
        return run_live(items, recording_id=recording_id_for(0, "demo"), save=args.save,
                        web=web, show=show, port=args.port, web_port=args.web_port)
    return _run_bridge(args, web=web, show=show)


def _run_bridge(args: argparse.Namespace, *, web: bool, show: bool) -> int:
    site = load_site(args.site)
    configure_process_logging("viewer", args.log_level)
    try:
        config = BridgeConfig(manufacturer=args.manufacturer, clock=args.clock,
                              period_s=args.period, duration_s=args.duration)
    except TelemetryError as exc:
        raise UserError(str(exc)) from exc
    # Ctrl-C and SIGTERM end the stream (KeyboardInterrupt, see run_live), never a flag a
    # node would poll: the viewer's own wait must be interruptible as well.
    stop = threading.Event()
    with node_session(connect=args.connect, config_file=args.config, name="viewer",
                      allow_remote=args.allow_remote) as session:
        bridge = FleetBridge(session, site, config)
        # A live fleet is no seeded run: a fresh id, so two sessions are not merged.
        return run_live(bridge.frames(stop), recording_id=str(uuid.uuid4()), save=args.save,
                        web=web, show=show, port=args.port, web_port=args.web_port,
                        name=f"{site.name} live")


def run_live(items: Iterable[SiteView | TelemetryFrame], *, recording_id: str,
             save: Path | None = None, web: bool | None = None, show: bool = True,
             wait: bool = True, port: int | None = None, web_port: int | None = None,
             name: str | None = None) -> int:
    """Log a live stream (a SiteView, then TelemetryFrames) to a viewer started here and/or
    to ``save``.

    ``show``: start a viewer (else ``save`` is needed). With ``wait`` the viewer stays up
    after the stream ends until it is closed or Ctrl-C; the web viewer's URL is printed on
    stdout. Ctrl-C or SIGTERM during the stream ends it; the file is complete either way.
    """
    with _terminate_as_exit():
        if not show:
            if save is None:
                raise UserError("nothing to do: no viewer and no --save file")
            # Nobody watches: send in larger batches (0.2 s of ticks at a time).
            recorder = FleetRecorder(recording_id=recording_id, save=save, name=name,
                                     config=RecorderConfig.for_live_viewer(flush_ticks=20))
            _log_stream(recorder, items)
            print(f"saved: {save}", flush=True)
            return 0
        recorder, viewer = open_live_viewer(recording_id=recording_id, save=save, web=web,
                                            name=name, port=port, web_port=web_port)
        with viewer:
            if viewer.web_url:
                print(f"web viewer: {viewer.web_url}", flush=True)
            interrupted = _log_stream(recorder, items)
            if save is not None:
                print(f"saved: {save}", flush=True)
            if wait and not interrupted:
                print("the stream has ended; close the viewer or press Ctrl-C to stop",
                      file=sys.stderr, flush=True)
                viewer.wait()
    return 0


def _log_stream(recorder: Any, items: Iterable[SiteView | TelemetryFrame]) -> bool:
    """Log every item, close the recorder; True when Ctrl-C (or SIGTERM) ended the stream."""
    with recorder:
        try:
            for item in items:
                if isinstance(item, SiteView):
                    recorder.log_site(item)
                else:
                    recorder.log_frame(item)
        except KeyboardInterrupt:
            log.info("viewer: interrupted; closing the recording")
            return True
        finally:
            # A generator (the bridge) unsubscribes now, before its session closes.
            close = getattr(items, "close", None)
            if close is not None:
                close()
    return False


def _open_file(rrd: Path, *, web: bool, port: int | None, web_port: int | None) -> int:
    if not rrd.is_file():
        raise UserError(f"{rrd}: no such recording file")
    with _terminate_as_exit():
        if web:
            with serve_web([rrd], grpc_port=port, web_port=web_port) as viewer:
                print(f"web viewer: {viewer.web_url}", flush=True)
                print("press Ctrl-C to stop", file=sys.stderr, flush=True)
                viewer.wait()
            return 0
        with spawn_native([rrd], port=port) as viewer:
            return viewer.wait()


@contextmanager
def _terminate_as_exit() -> Iterator[None]:
    """SIGTERM unwinds like Ctrl-C, so the viewer process started here is stopped too."""
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
