"""``agvfleet bench sim --record``: what recording to Rerun costs the simulator's real-time factor.

The goal: recording may cost at most 30 % of the real-time factor at 20
AGVs, i.e. ``RTF with recording >= 0.7 x RTF without``. Each measurement runs the
real :class:`~sim.runner.FleetRunner` at busy demand (the site's job generators x
AGVs / 4, as the main table of ``agvfleet bench sim``) twice from the same seed:
once without a frame sink (no frames are built) and once recording every
``--record-every``-th tick to an .rrd file through
:class:`~fleet.viewer.rerun_log.FleetRecorder`, as ``agvfleet sim --record``
does. Runs alternate (plain, recorded, plain, ...) ``--repeats`` times and the
fastest of each kind is kept, since the machine is shared and the slower runs
measure the neighbours. Timing starts after the warm-up and ends once the
recording is closed (last rows sent, footer written).

Printed side by side: both RTFs by wall time and by this process's CPU time
(every thread, the SDK's encoder and file writer included), their ratio, the
recorder's share split into frame building (``FleetRunner._frame``: the agents'
views, job lines) and logging (``FleetRecorder.log_frame``) per recorded frame,
and the file size per simulated minute.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from fleet.site import Site, load_site
from fleet.telemetry.frames import TelemetryFrame
from fleet.viewer.entities import recording_id_for
from fleet.viewer.rerun_log import FleetRecorder
from sim.runner import FleetRunner, RunConfig

__all__ = ["GOAL_RATIO", "RecordCase", "RecordTiming", "add_record_arguments",
           "format_record_row", "measure_recording", "report_record_goal", "run_record",
           "time_run"]

# Recording may cost at most 30 % of the real-time factor.
GOAL_RATIO = 0.7
_AGVS_PER_DEMAND = 4.0


@dataclass(frozen=True)
class RecordTiming:
    """One timed run: simulated s, wall s, CPU s, frame building s, logging s, frames
    recorded and file bytes (0 when nothing was recorded)."""

    sim_s: float
    wall_s: float
    cpu_s: float
    frame_s: float = 0.0
    log_s: float = 0.0
    frames: int = 0
    file_bytes: int = 0

    @property
    def rtf(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s

    @property
    def cpu_rtf(self) -> float:
        """Simulated seconds per CPU second of this process."""
        return self.sim_s / self.cpu_s


@dataclass(frozen=True)
class RecordCase:
    """The fastest plain and recorded runs of one fleet size."""

    agvs: int
    record_every: int
    plain: RecordTiming
    recorded: RecordTiming

    @property
    def ratio(self) -> float:
        """RTF with recording over RTF without (wall time); the goal is >= GOAL_RATIO."""
        return self.recorded.rtf / self.plain.rtf

    @property
    def cpu_ratio(self) -> float:
        """The same ratio by CPU time."""
        return self.recorded.cpu_rtf / self.plain.cpu_rtf


def time_run(site: Site, *, agvs: int, minutes: float, warmup_minutes: float, seed: int,
             record_every: int | None, out_dir: Path) -> RecordTiming:
    """One run of ``warmup_minutes + minutes`` simulated minutes, timed after the warm-up;
    ``record_every``: record every N-th tick to ``out_dir`` (None: no recording)."""
    warm_s = 60.0 * round(warmup_minutes)
    runner = FleetRunner(site, RunConfig(agvs=agvs, hours=(warm_s + 60.0 * minutes) / 3600.0,
                                         seed=seed, frame_every=record_every or 1))
    spent = {"frame": 0.0, "log": 0.0, "frames": 0}
    marks = {"wall": time.perf_counter(), "cpu": time.process_time(), "sim": 0.0}

    def progress(t: float, end: float) -> None:
        # called once per simulated minute, at the end of a tick
        if abs(t - warm_s) < 1e-6:
            marks.update(wall=time.perf_counter(), cpu=time.process_time(), sim=t)
            spent.update(frame=0.0, log=0.0, frames=0)

    if record_every is None:
        result = runner.run(progress=progress)
        wall, cpu = time.perf_counter() - marks["wall"], time.process_time() - marks["cpu"]
        return RecordTiming(result.kpis.sim_seconds - marks["sim"], wall, cpu)
    build = runner._frame

    def timed_frame(result: object) -> TelemetryFrame:
        t0 = time.perf_counter()
        try:
            return build(result)  # type: ignore[arg-type]
        finally:
            spent["frame"] += time.perf_counter() - t0

    runner._frame = timed_frame  # type: ignore[method-assign]
    path = out_dir / f"bench-{agvs}.rrd"
    with FleetRecorder(save=path, recording_id=recording_id_for(seed, f"bench:{agvs}")) as rec:
        rec.log_site(runner.site_view())

        def sink(frame: TelemetryFrame) -> None:
            t0 = time.perf_counter()
            rec.log_frame(frame)
            spent["log"] += time.perf_counter() - t0
            spent["frames"] += 1

        result = runner.run(progress=progress, frames=sink)
    wall, cpu = time.perf_counter() - marks["wall"], time.process_time() - marks["cpu"]
    return RecordTiming(result.kpis.sim_seconds - marks["sim"], wall, cpu,
                        frame_s=spent["frame"], log_s=spent["log"], frames=int(spent["frames"]),
                        file_bytes=path.stat().st_size)


def measure_recording(site: Site, *, agvs: int, minutes: float, warmup_minutes: float = 2.0,
                      seed: int = 1, record_every: int = 1, repeats: int = 2) -> RecordCase:
    """Plain and recorded runs at busy demand, alternating, ``repeats`` of each; the fastest."""
    busy = site.with_demand_scale(max(agvs / _AGVS_PER_DEMAND, 1.0))
    plain: list[RecordTiming] = []
    recorded: list[RecordTiming] = []
    with tempfile.TemporaryDirectory(prefix="agvfleet-bench-") as tmp:
        for _ in range(max(repeats, 1)):
            for every, runs in ((None, plain), (record_every, recorded)):
                runs.append(time_run(busy, agvs=agvs, minutes=minutes,
                                     warmup_minutes=warmup_minutes, seed=seed,
                                     record_every=every, out_dir=Path(tmp)))
    return RecordCase(agvs, record_every, min(plain, key=lambda r: r.wall_s),
                      min(recorded, key=lambda r: r.wall_s))


def format_record_header() -> str:
    """The column names of the recording rows."""
    return (f"{'AGVs':>4} {'every':>5} | {'RTF plain':>9} {'RTF rec':>8} {'ratio':>6} | "
            f"{'cpu plain':>9} {'cpu rec':>8} {'ratio':>6} | {'frame':>6} {'log':>6} "
            f"{'ms/frame':>8} | {'MB/min':>6}")


def format_record_row(c: RecordCase) -> str:
    """One fleet size: both RTFs (wall, CPU), their ratios, ms per recorded frame."""
    r = c.recorded
    frames = max(r.frames, 1)
    return (f"{c.agvs:>4} {c.record_every:>5} | {c.plain.rtf:>8.1f}x {r.rtf:>7.1f}x "
            f"{c.ratio:>6.2f} | {c.plain.cpu_rtf:>8.1f}x {r.cpu_rtf:>7.1f}x {c.cpu_ratio:>6.2f} | "
            f"{1e3 * r.frame_s / frames:>6.3f} {1e3 * r.log_s / frames:>6.3f} "
            f"{1e3 * (r.frame_s + r.log_s) / frames:>8.3f} | "
            f"{r.file_bytes / 1e6 / (r.sim_s / 60.0):>6.2f}")


def report_record_goal(cases: list[RecordCase], out: TextIO, *, goal_agvs: int = 20) -> bool:
    """Print the goal line; whether recording keeps >= 70 % of the RTF at ``goal_agvs``."""
    at_goal = [c for c in cases if c.agvs == goal_agvs]
    if not at_goal:
        print(f"goal: recording costs <= {100 * (1 - GOAL_RATIO):.0f} % of the RTF at "
              f"{goal_agvs} AGVs: not measured", file=out)
        return False
    c = at_goal[0]
    met = c.ratio >= GOAL_RATIO
    print(f"goal: recording costs <= {100 * (1 - GOAL_RATIO):.0f} % of the RTF at {goal_agvs} "
          f"AGVs: {'met' if met else 'MISSED'} (it costs {100 * (1 - c.ratio):.0f} % by wall "
          f"time, {100 * (1 - c.cpu_ratio):.0f} % by CPU time; {c.recorded.rtf:.1f}x with, "
          f"{c.plain.rtf:.1f}x without)", file=out)
    return met


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``agvfleet bench sim --record``."""
    parser.add_argument("--record", action="store_true",
                        help="measure what recording to Rerun costs instead: RTF with and "
                             "without `agvfleet sim --record` at --record-agvs AGVs")
    parser.add_argument("--record-agvs", type=int, nargs="+", default=[20], metavar="N",
                        help="with --record: fleet sizes (default 20, the goal's)")
    parser.add_argument("--record-every", type=int, default=1, metavar="N",
                        help="with --record: record every N-th tick (default 1)")
    parser.add_argument("--repeats", type=int, default=2,
                        help="with --record: runs of each kind; the fastest is kept (default 2)")


def run_record(args: argparse.Namespace, out: TextIO) -> int:
    """``agvfleet bench sim --record``: the rows and the goal line."""
    if any(n < 1 for n in args.record_agvs):
        raise ValueError(f"--record-agvs must be >= 1, got {args.record_agvs}")
    if args.record_every < 1:
        raise ValueError(f"--record-every must be >= 1, got {args.record_every}")
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    site = load_site(args.site)
    if max(args.record_agvs) > len(site.agvs):
        raise ValueError(f"site {site.name!r} has {len(site.agvs)} AGVs; asked for "
                         f"{max(args.record_agvs)}")
    print(f"agvfleet bench sim --record: {site.name}, busy demand, {args.minutes:g} simulated "
          f"min per run after {round(args.warmup)} min of warm-up, seed {args.seed}; plain and "
          f"recorded runs alternate, fastest of {args.repeats} each;", file=out)
    print("RTF by wall time and by this process's CPU time (recorder threads included); "
          "frame = building a frame, log = FleetRecorder.log_frame, in ms per recorded frame; "
          "MB of .rrd per simulated minute", file=out)
    print(format_record_header(), file=out, flush=True)
    cases = []
    for n in args.record_agvs:
        case = measure_recording(site, agvs=n, minutes=args.minutes,
                                 warmup_minutes=args.warmup, seed=args.seed,
                                 record_every=args.record_every, repeats=args.repeats)
        cases.append(case)
        print(format_record_row(case), file=out, flush=True)
    report_record_goal(cases, out)
    return 0
