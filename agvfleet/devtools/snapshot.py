"""A picture of a site's fleet mid-run: map, zones, walkways, stations, AGVs with their
remaining paths, people and pallets, as one PNG.

    python -m agvfleet.devtools.snapshot docs/images/printing-factory.png
    python -m agvfleet.devtools.snapshot out.png --site warehouse --agvs 20 --duration 5m

It runs :class:`sim.runner.FleetRunner` (the run of ``agvfleet sim`` with the same site,
fleet size and seed) for ``--duration`` of site time and draws the telemetry frame of the
last tick, north up. A tool for the documentation, not a test.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from agvfleet.commands.durations import duration_arg, duration_or_zero_arg
from fleet.site import Site, load_site
from fleet.telemetry.frames import TelemetryFrame

__all__ = ["STATUS_COLOURS", "draw", "frame_at", "main"]

#: AGV fill colour per AgvView.status (RGB).
STATUS_COLOURS: dict[str, tuple[int, int, int]] = {
    "idle": (150, 150, 150), "to_pickup": (30, 110, 230), "picking": (0, 170, 200),
    "to_dropoff": (0, 150, 60), "dropping": (110, 190, 0), "charging": (240, 200, 0),
    "parking": (120, 120, 210), "yielding": (240, 130, 0), "stuck": (220, 0, 0),
    "error": (220, 0, 0), "lost": (90, 0, 0)}
_WALL = (95, 95, 95)
_WALKWAY = (255, 170, 60)
_PERSON = (230, 60, 150)
_PALLET = (150, 95, 30)
_STATION = (40, 40, 40)


def frame_at(site: Site, *, agvs: int, minutes: float, seed: int,
             pallet_within_min: float = 0.0) -> TelemetryFrame:
    """The telemetry frame after ``minutes`` of site time; with ``pallet_within_min`` the
    first frame (every 30 s) from then on, up to that many minutes later, in which a pallet
    stands, or the last one if none does."""
    from sim.runner import FleetRunner, RunConfig

    every = 300                               # ticks of 0.1 s: a frame every 30 s
    start = 60.0 * minutes
    frames: list[TelemetryFrame] = []

    def keep(frame: TelemetryFrame) -> None:
        if frame.t >= start - 1e-6 and not (frames and frames[-1].pallets):
            frames.append(frame)

    hours = (minutes + pallet_within_min) / 60.0
    runner = FleetRunner(site, RunConfig(agvs=agvs, hours=hours, seed=seed, frame_every=every))
    runner.run(frames=keep)
    if not frames:
        raise ValueError(f"no frame after {minutes} min")
    return next((f for f in frames if f.pallets), frames[-1]) if pallet_within_min else \
        frames[0]


def draw(site: Site, frame: TelemetryFrame, *, px_per_cell: int = 4) -> Image.Image:
    """``frame`` over ``site``'s map as an RGB image, north up, with a legend."""
    grid = site.grid
    h, w = grid.height, grid.width
    rgb = np.full((h, w, 3), 255, np.uint8)
    rgb[grid.blocked] = _WALL
    legend_h = 28
    map_img = Image.fromarray(rgb[::-1]).resize((w * px_per_cell, h * px_per_cell),
                                                Image.Resampling.NEAREST)
    img = Image.new("RGB", (map_img.width, map_img.height + legend_h), (255, 255, 255))
    img.paste(map_img, (0, 0))
    pen = ImageDraw.Draw(img, "RGBA")
    scale = px_per_cell / grid.resolution     # pixels per metre

    def px(x: float, y: float) -> tuple[float, float]:
        fx, fy = grid.world_to_cell_float(x, y)
        return ((fx + 0.5) * px_per_cell, (h - (fy + 0.5)) * px_per_cell)

    for zone in site.spec.zones:
        fill = (0, 120, 255, 40) if zone.kind == "same_direction" else (255, 0, 120, 45)
        pen.polygon([px(float(x), float(y)) for x, y in zone.vertices()], fill=fill)
    for line in site.walkway_lines():
        pen.line([px(float(x), float(y)) for x, y in line], fill=(*_WALKWAY, 255), width=2)
    for st in site.stations:
        x, y = px(st.pose.x, st.pose.y)
        r = 0.35 * scale
        pen.rectangle([x - r, y - r, x + r, y + r], outline=(*_STATION, 255), width=1)
        if st.kind.value not in ("parking", "charger"):
            box = pen.textbbox((x + r + 3, y - 5), st.name)
            pen.rectangle([box[0] - 1, box[1] - 1, box[2] + 1, box[3] + 1],
                          fill=(255, 255, 255, 200))
            pen.text((x + r + 3, y - 5), st.name, fill=(*_STATION, 255))
    for job in frame.jobs:
        pen.line([px(*job.pickup), px(*job.dropoff)], fill=(0, 0, 0, 30), width=1)
    for pallet in frame.pallets:
        pen.rectangle([px(pallet.x0, pallet.y1), px(pallet.x1, pallet.y0)],
                      fill=(*_PALLET, 220), outline=(80, 50, 10, 255))
    for agv in frame.agvs:
        colour = STATUS_COLOURS.get(agv.status, (0, 0, 0))
        if agv.path is not None and len(agv.path) > 1:
            pen.line([px(float(x), float(y)) for x, y in agv.path],
                     fill=(*colour, 150), width=2)
    for person in frame.people:
        x, y = px(person.x, person.y)
        r = person.radius * scale
        pen.ellipse([x - r, y - r, x + r, y + r], fill=(*_PERSON, 255))
    for agv in frame.agvs:
        colour = STATUS_COLOURS.get(agv.status, (0, 0, 0))
        x, y = px(agv.x, agv.y)
        r = agv.radius * scale
        pen.ellipse([x - r, y - r, x + r, y + r], fill=(*colour, 230),
                    outline=(0, 0, 0, 255), width=2 if agv.loaded else 1)
        pen.line([(x, y), (x + r * math.cos(agv.theta), y - r * math.sin(agv.theta))],
                 fill=(0, 0, 0, 255), width=2)
    _legend(pen, frame, site, top=map_img.height, width=img.width)
    return img


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else many or one + 's'}"


def _legend(pen: ImageDraw.ImageDraw, frame: TelemetryFrame, site: Site, *, top: int,
            width: int) -> None:
    y = top + 8
    x = 6
    text = (f"{site.name}, t = {frame.t / 60:.1f} min: {_count(len(frame.agvs), 'AGV')}, "
            f"{_count(len(frame.people), 'person', 'people')}, "
            f"{_count(len(frame.pallets), 'pallet')}   ")
    pen.text((x, y), text, fill=(0, 0, 0, 255))
    x += int(pen.textlength(text)) + 6
    shown = sorted({a.status for a in frame.agvs})
    items = [(s.replace("_", " "), STATUS_COLOURS.get(s, (0, 0, 0))) for s in shown]
    items += [("person", _PERSON), ("pallet", _PALLET), ("walkway", _WALKWAY)]
    for label, colour in items:
        if x > width - 60:
            break
        pen.ellipse([x, y, x + 10, y + 10], fill=(*colour, 255))
        pen.text((x + 14, y), label, fill=(0, 0, 0, 255))
        x += 14 + int(pen.textlength(label)) + 12


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: run, draw, save."""
    parser = argparse.ArgumentParser(prog="python -m agvfleet.devtools.snapshot",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the PNG to write")
    parser.add_argument("--site", default="printing-factory",
                        help="a site file or bundled site name (default printing-factory)")
    parser.add_argument("--agvs", type=int, default=8, help="fleet size (default 8)")
    parser.add_argument("--duration", type=duration_arg, default="20m", metavar="TIME",
                        help="site time before the picture (default 20m)")
    parser.add_argument("--pallet-within", type=duration_or_zero_arg, default="30m",
                        metavar="TIME",
                        help="wait up to this long after --duration for a pallet to stand "
                             "(default 30m; 0: take the frame at --duration)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--px", type=int, default=4, help="pixels per map cell (default 4)")
    args = parser.parse_args(argv)
    if args.px < 1:
        parser.error("--px must be >= 1")
    site = load_site(args.site)
    frame = frame_at(site, agvs=args.agvs, minutes=args.duration / 60.0,
                     seed=args.seed, pallet_within_min=args.pallet_within / 60.0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    draw(site, frame, px_per_cell=args.px).save(args.out, optimize=True)
    print(f"{args.out}: t = {frame.t:.1f} s, {_count(len(frame.agvs), 'AGV')}, "
          f"{_count(len(frame.people), 'person', 'people')}, "
          f"{_count(len(frame.pallets), 'pallet')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
