"""``agvfleet bench observers``: a lockstep fleet beside outside subscribers that keep up badly.

Each round runs ``agvfleet up SITE --agvs N --duration T --seed S --json`` three times in a
row, each with its own router: alone; beside a subscriber on ``--key`` (``**`` by default:
everything the fleet sends) whose callback takes ``--delay-ms`` per message (a monitor that
validates every message); and beside one whose callback never returns after its first
message (a frozen viewer). The router sends data toward such outsiders with congestion
control DROP, so the fleet must run as it runs alone: the same trajectory digest and KPIs
(wall-clock fields aside) in every round, in comparable wall time. The rounds interleave
the three runs so that a change of the machine's load hits all three alike.

Printed per round: each run's wall time (up's start to its exit, s), its ratio to the run
alone of that round, whether digest and KPIs equal the first run alone, and how many
messages the outsider took. Then the summary and the goals.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn, TextIO

from agvfleet.bench.jsonout import add_json_argument, write_json
from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg, format_duration
from agvfleet.launch import Launched, Launcher, free_endpoint

__all__ = ["add_arguments", "run"]

#: The variants of one round, in the order they run.
VARIANTS = ("alone", "slow", "hung")
# What differs between two runs of one lockstep simulation: the wall clock only.
_WALL_FIELDS = ("wall_seconds", "real_time_factor")
# Bound of one run of up, s: minutes of processes on a loaded 2-core box.
_RUN_BOUND_S = 1800.0
# Bound of an outsider's start and subscription, s (it waits for up's router).
_OUTSIDER_BOUND_S = 300.0
# Goal: the median over rounds of a run's wall time against the run alone of its round.
_WALL_RATIO_GOAL = 1.10


@dataclass
class _Run:
    """One run of up: its KPIs, its wall time and what the outsider took."""

    variant: str
    wall_s: float
    kpis: dict[str, Any]
    messages: int | None        # None: no outsider


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    parser.add_argument("--site", default="printing-factory",
                        help="a site file or a bundled site name")
    parser.add_argument("--rounds", type=int, default=10,
                        help="rounds of alone, slow and hung, one after the other")
    parser.add_argument("--agvs", type=int, default=4, help="AGVs of each run")
    parser.add_argument("--duration", type=duration_arg, default="400s", metavar="TIME",
                        help="site time of each run: 400s, 10m")
    parser.add_argument("--seed", type=int, default=1, help="the runs' seed")
    parser.add_argument("--key", default="**", help="what the outsiders subscribe to")
    parser.add_argument("--delay-ms", type=float, default=20.0,
                        help="the slow outsider's time per message, ms")
    add_json_argument(parser)


def _fail(message: str) -> NoReturn:
    raise UserError(message)


def _start_outsider(launcher: Launcher, mode: str, endpoint: str, args: argparse.Namespace
                    ) -> Launched:
    """The outside subscriber process, one of the run's launcher's."""
    return launcher.start_program(
        f"outsider-{mode}", [sys.executable, "-m", "agvfleet.bench.outsider", "--connect",
                             endpoint, "--mode", mode, "--key", args.key, "--delay-ms",
                             f"{args.delay_ms:g}"])


def _messages(outsider: Launched) -> int:
    match = re.search(r"stopping after (\d+) messages", outsider.log_text())
    if match is None:
        _fail(f"the outsider did not say how many messages it took\n{outsider.tail()}")
    return int(match.group(1))


def _one_run(variant: str, args: argparse.Namespace, log_dir: Path) -> _Run:
    """Run up once, beside the outsider of ``variant`` (none when alone)."""
    endpoint = free_endpoint()
    with Launcher(log_dir) as launcher:
        started = time.monotonic()
        up = launcher.start("up", ["up", args.site, "--agvs", str(args.agvs), "--duration",
                                   format_duration(args.duration), "--seed", str(args.seed),
                                   "--endpoint", endpoint, "--json"])
        outsider = None if variant == "alone" else _start_outsider(launcher, variant,
                                                                   endpoint, args)
        if outsider is not None:
            outsider.wait_ready(r"ready: outsider", timeout_s=_OUTSIDER_BOUND_S)
        status = up.popen.wait(_RUN_BOUND_S)
        wall_s = time.monotonic() - started
        if status != 0:
            _fail(f"up ({variant}) exited with status {status}\n{up.tail(40)}")
        lines = [line for line in up.log_text().splitlines() if line.startswith("{")]
        if not lines:
            _fail(f"up ({variant}) printed no KPIs\n{up.tail(40)}")
        kpis: dict[str, Any] = json.loads(lines[-1])
        messages = None
        if outsider is not None:
            if not outsider.running or "first message on" not in outsider.log_text():
                _fail(f"the {variant} outsider was not there to the end, taking messages\n"
                      f"{outsider.tail()}")
            outsider.stop()
            messages = _messages(outsider)
    return _Run(variant, wall_s, kpis, messages)


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return ({k: v for k, v in a.items() if k not in _WALL_FIELDS}
            == {k: v for k, v in b.items() if k not in _WALL_FIELDS})


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Run the rounds and print the table and the goals."""
    if args.rounds < 1 or args.agvs < 1:
        _fail("--rounds and --agvs must be at least 1")
    print(f"agvfleet bench observers: up {args.site} --agvs {args.agvs} --duration "
          f"{format_duration(args.duration)} --seed {args.seed}; {args.rounds} rounds of "
          f"alone, slow ({args.delay_ms:g} ms a message) and hung, outsiders on "
          f"{args.key!r}", file=out)
    print(f"{'round':>5} {'alone s':>8} {'slow s':>8} {'ratio':>6} {'msgs':>7} "
          f"{'hung s':>8} {'ratio':>6} {'msgs':>5}  same digest and KPIs as alone", file=out)
    rounds: list[dict[str, _Run]] = []
    reference: dict[str, Any] | None = None
    logs = Path(tempfile.mkdtemp(prefix="agvfleet-observers-"))
    try:
        for index in range(1, args.rounds + 1):
            runs = {v: _one_run(v, args, logs / f"round{index}-{v}") for v in VARIANTS}
            rounds.append(runs)
            if reference is None:
                reference = runs["alone"].kpis
            same = ", ".join(f"{v} {'yes' if _same(r.kpis, reference) else 'NO'}"
                             for v, r in runs.items())
            alone = runs["alone"].wall_s
            print(f"{index:>5} {alone:>8.1f} {runs['slow'].wall_s:>8.1f} "
                  f"{runs['slow'].wall_s / alone:>6.2f} {runs['slow'].messages:>7} "
                  f"{runs['hung'].wall_s:>8.1f} {runs['hung'].wall_s / alone:>6.2f} "
                  f"{runs['hung'].messages:>5}  {same}", file=out, flush=True)
    except UserError as exc:
        raise UserError(f"{exc} (every run's logs are kept in {logs})") from None
    shutil.rmtree(logs, ignore_errors=True)
    assert reference is not None
    figures = _summary(rounds, reference)
    for variant in VARIANTS:
        f = figures[variant]
        ratio = ("" if variant == "alone" else
                 f", wall against alone median {f['wall_ratio_median']:.2f} "
                 f"({f['wall_ratio_min']:.2f}-{f['wall_ratio_max']:.2f})")
        print(f"{variant:>6}: same digest and KPIs {f['same']}/{args.rounds}, wall median "
              f"{f['wall_median_s']:.1f} s{ratio}", file=out)
    print(f"jobs done {reference['jobs_completed']}, accounted {reference['accounted']}, "
          f"digest {reference['trajectory_digest'][:16]}...", file=out)
    same_all = all(figures[v]["same"] == args.rounds for v in VARIANTS)
    wall_ok = all(figures[v]["wall_ratio_median"] <= _WALL_RATIO_GOAL for v in ("slow", "hung"))
    print(f"goal: every run the digest and KPIs of the run alone: "
          f"{'met' if same_all else 'MISSED'}", file=out)
    print(f"goal: wall time beside an outsider within {100 * (_WALL_RATIO_GOAL - 1):.0f} % of "
          f"the run alone (median over rounds): {'met' if wall_ok else 'MISSED'}", file=out)
    if args.json is not None:
        write_json(args.json, "observers", args, {
            "rounds": [{v: {"wall_s": r.wall_s, "messages": r.messages,
                            "same_as_alone": _same(r.kpis, reference)}
                        for v, r in runs.items()} for runs in rounds],
            "summary": figures, "trajectory_digest": reference["trajectory_digest"],
            "jobs_completed": reference["jobs_completed"],
            "goals": {"same": same_all, "wall": wall_ok}})
    return 0 if same_all else 1


def _summary(rounds: list[dict[str, _Run]], reference: dict[str, Any]
             ) -> dict[str, dict[str, Any]]:
    """Per variant: runs equal to the reference, wall median, ratio to alone per round."""
    figures: dict[str, dict[str, Any]] = {}
    for variant in VARIANTS:
        walls = [r[variant].wall_s for r in rounds]
        ratios = [r[variant].wall_s / r["alone"].wall_s for r in rounds]
        figures[variant] = {
            "same": sum(_same(r[variant].kpis, reference) for r in rounds),
            "wall_median_s": statistics.median(walls),
            "wall_ratio_median": statistics.median(ratios),
            "wall_ratio_min": min(ratios), "wall_ratio_max": max(ratios),
        }
    return figures
