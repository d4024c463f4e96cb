"""Micro-benchmark of the recorder: wall time per tick of ``log_frame`` at a busy site.

    python -m agvfleet.bench.recorder [--ticks 3000] [--agvs 20] [--save DIR]

Frames (20 AGVs, 10 people, 5 pallets, 20 job lines by default) are made first,
so only the recorder is timed: ``log_frame`` for every frame plus the final
``close`` (last flush, footer), divided by the tick count. Printed per
configuration beside the recorder's budget of 0.4 ms per tick (see BUDGET_MS).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from fleet.telemetry.frames import TelemetryFrame
from fleet.viewer.entities import recording_id_for
from fleet.viewer.rerun_log import FleetRecorder, RecorderConfig
from fleet.viewer.synthetic import FrameSizes, synthetic_frames, synthetic_site

__all__ = ["BUDGET_MS", "main", "time_recording"]

# Recording may cost at most 30% of the real-time factor: RTF_rec >= 0.7 RTF, i.e.
# sim + rec <= sim / 0.7, rec <= 0.43 sim. At 60x a 0.1 s tick has sim = 1.67 ms, so
# rec <= 0.71 ms; the tighter figure below leaves room for a slower simulator tick.
BUDGET_MS = 0.4


def time_recording(frames: Sequence[TelemetryFrame], path: Path, config: RecorderConfig
                   ) -> tuple[float, float, int]:
    """(wall ms per tick, process CPU ms per tick, file bytes) of recording ``frames``.

    CPU time counts every thread, the SDK's encoder and file writer included.
    """
    site = synthetic_site()
    cpu = time.process_time()
    start = time.perf_counter()
    with FleetRecorder(save=path, recording_id=recording_id_for(0, "bench"),
                       config=config) as rec:
        rec.log_site(site)
        for frame in frames:
            rec.log_frame(frame)
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - cpu
    return elapsed / len(frames) * 1e3, cpu / len(frames) * 1e3, path.stat().st_size


def main(argv: Sequence[str] | None = None) -> int:
    """Print ms per tick and file size per configuration."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--agvs", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs per configuration; the fastest is reported (the machine is "
                             "shared, the slower runs measure the neighbours)")
    parser.add_argument("--save", type=Path, default=None, help="keep the .rrd files here")
    args = parser.parse_args(argv)
    sizes = FrameSizes(agvs=args.agvs)
    site = synthetic_site()
    frames = list(synthetic_frames(site, ticks=args.ticks, sizes=sizes))
    with_cands = list(synthetic_frames(
        site, ticks=args.ticks, sizes=FrameSizes(agvs=args.agvs, candidates=15)))
    configs = [
        ("every=1, flush 50", RecorderConfig(flush_ticks=50), frames),
        ("every=1, flush 200", RecorderConfig(flush_ticks=200), frames),
        ("live preset (every=1, flush 5)", RecorderConfig.for_live_viewer(), frames),
        ("decimated (every=2, flush 200)", RecorderConfig(every=2), frames),
        ("candidates x15 (every=1)", RecorderConfig(candidates=True), with_cands),
    ]
    print(f"recorder wall time per tick (fastest of {args.repeats}), {args.ticks} ticks, "
          f"{sizes.agvs} AGVs, {sizes.people} people, {sizes.pallets} pallets, {sizes.jobs} "
          f"job lines; budget {BUDGET_MS:.2f} ms/tick")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.save or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for i, (label, config, data) in enumerate(configs):
            runs = [time_recording(data, out / f"bench_{i}.rrd", config)
                    for _ in range(max(args.repeats, 1))]
            ms, cpu, size = min(runs)
            slowest = max(r[0] for r in runs)
            print(f"  {label:32s} {ms:6.3f} ms/tick ({ms / BUDGET_MS:4.2f} x budget), "
                  f"cpu {cpu:6.3f}, slowest {slowest:6.3f}; {size / len(data) / 1e3:6.2f} kB/tick")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
