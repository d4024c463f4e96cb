"""Write ``docs/benchmarks.md`` from the benchmarks' JSON output (``agvfleet bench NAME
--json FILE``): one table per benchmark with the command that produced it, and the
machine described once.

    python -m agvfleet.devtools.benchmarks_md docs/benchmarks --out docs/benchmarks.md

Every ``*.json`` file of the folder is one benchmark's run (see
:mod:`agvfleet.bench.jsonout`) or a campaign's (``agvfleet campaign --record FILE``); they
are shown in the order ``agvfleet bench --help`` lists the benchmarks, the campaign after
``fleet``. The document says nothing the files do not hold.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agvfleet.bench import BENCHMARKS

__all__ = ["load_records", "main", "render"]

Record = dict[str, Any]

_MACHINE_FIELDS = (("cpu", "CPU"), ("cores", "cores"), ("system", "system"),
                   ("python", "Python"), ("numpy", "numpy"), ("numba", "numba"))


def load_records(folder: Path) -> list[Record]:
    """Every benchmark record of ``folder``, in registry order; ValueError names a file that
    is not one."""
    names = [b.name for b in BENCHMARKS]
    names.insert(names.index("fleet") + 1, "campaign")
    order = {name: i for i, name in enumerate(names)}
    records = []
    for path in sorted(folder.glob("*.json")):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: not a JSON file ({exc})") from None
        if not isinstance(record, dict) or not all(k in record for k in
                                                   ("benchmark", "command", "machine")):
            raise ValueError(f"{path}: not a benchmark record (needs benchmark, command and "
                             f"machine; written by 'agvfleet bench NAME --json FILE' or "
                             f"'agvfleet campaign --record FILE')")
        if record["benchmark"] not in order:
            raise ValueError(f"{path}: unknown benchmark {record['benchmark']!r}")
        records.append(record)
    if not records:
        raise ValueError(f"{folder}: no benchmark records (*.json)")
    return sorted(records, key=lambda r: order[r["benchmark"]])


# ------------------------------------------------------------------ formatting
def _num(value: Any, digits: int = 1, suffix: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}{suffix}"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _met(ok: Any) -> str:
    return "met" if ok else "missed"


def _machine_text(m: dict[str, Any]) -> str:
    return ", ".join(f"{label} {m[key]}" for key, label in _MACHINE_FIELDS
                     if m.get(key) is not None)


# ----------------------------------------------------------------- per benchmark
def _planner_peers(section: dict[str, Any]) -> list[str]:
    rows = []
    for name, e in section["peers"].items():
        speed = ("" if "speedup_median" not in e else
                 f"{_num(e['speedup_median'], 2)}x (p10 {_num(e['speedup_p10'], 2)}x)")
        rows.append([name, _num(e["median_ms"], 3), _num(e["mean_ms"], 3),
                     f"{e['optimal']}/{section['queries']}",
                     _num(e.get("length_ratio_mean"), 4), str(e["corner_cuts"]), speed])
    return _table(["planner", "median ms", "mean ms", "optimal", "length / optimum",
                   "corner cuts", "agvfleet A* faster (median per query)"], rows)


def _planner(r: Record) -> list[str]:
    out: list[str] = []
    if "movingai" in r:
        s = r["movingai"]
        a = s["all_rows"]
        out += [f"MovingAI `.scen` rows, peers on {s['queries']} of them; agvfleet A* alone on "
                f"all {a['rows']} rows: optimum matched on {a['matched']}, median "
                f"{_num(a['median_ms'], 3)} ms per query.", "", *_planner_peers(s), ""]
    if "warehouse" in r:
        s = r["warehouse"]
        out += [f"ROS warehouse map, {s['queries']} seeded random pairs (optimal: the length "
                f"networkx finds).", "", *_planner_peers(s), ""]
    if "improved" in r:
        s = r["improved"]
        rows = [[name, str(e["rows"]), _num(e["expansions"], 3), _num(e["cost"], 4),
                 _num(e["time"], 2)] for name, e in s["pooled"].items()]
        out += ["Improved A* against classic A*, every `.scen` row with a path, pooled "
                "(medians of per-row ratios improved / classic):", "",
                *_table(["variant", "rows", "expanded nodes", "path cost", "time"], rows), ""]
        if "goal_met" in s:
            out += [f"Goal <= 0.5x expansions at <= 1.05x cost at the default W: "
                    f"{_met(s['goal_met'])}; bound cost <= W x optimal on every row: "
                    f"{'held' if s.get('bound_ok') else 'broken'}.", ""]
    return out


def _dwa(r: Record) -> list[str]:
    rows = [[c["name"], _num(c["compiled_us"], 1), _num(c["loop_us"], 0),
             _num(c["speedup"], 0, "x"), f"{c['same_command']}/{c['states']}"]
            for c in r["cases"]]
    g = r["goals"]
    return [f"One {r['mode']} DWA step, {r['samples']} (v, w) candidates of "
            f"{r['rollout_steps']} rollout steps; medians over states of per-state medians.",
            "", *_table(["case", "compiled us/step", "Python loop us/step", "speed-up",
                         "same command"], rows), "",
            f"Goal >= {g['speedup']:g}x the loop: {_met(g['speedup_met'])}; goal <= "
            f"{g['step_us']:g} us per step with 10 moving obstacles: {_met(g['step_met'])}.", ""]


def _transport(r: Record) -> list[str]:
    g = r["goals"]
    rows = [
        ["VDA 5050 states offered", f"{_num(r['offered_per_s'], 0)} per s ({r['agvs']} AGVs "
                                    f"x {r['rate_hz']:g} Hz)"],
        ["states ingested by the dispatcher", f"{_num(r['ingested_per_s'], 0)} per s "
                                              f"({r['dropped']} dropped)"],
        ["dispatcher CPU", f"{_num(r['cpu_share'], 2)} of a core "
                           f"(goal < {g['cpu_share']:g}: {_met(g['cpu_met'])})"],
        ["job submit -> order, p50 / p99",
         f"{_num(r['latency_p50_ms'], 2)} / {_num(r['latency_p99_ms'], 2)} ms "
         f"(n = {r['latency_n']}; goal p99 < {g['p99_ms']:g} ms: {_met(g['p99_met'])})"],
        ["peer: bare zenoh query round trip, p50 / p99",
         f"{_num(r['floor_p50_ms'], 2)} / {_num(r['floor_p99_ms'], 2)} ms"],
    ]
    over = ("vendor AGVs' states over an MQTT broker" if r.get("transport") == "mqtt"
            else "agents' states over zenoh")
    return [f"Router, dispatcher and a load generator as processes on loopback, {over}, "
            f"{_num(r['window_s'], 0)} s measured.", "", *_table(["figure", "value"], rows), ""]


def _api(r: Record) -> list[str]:
    g = r["goals"]
    rows = [
        ["GET /api/v1/agvs, p50 / p99", f"{_num(r['get_agvs_p50_ms'], 2)} / "
                                        f"{_num(r['get_agvs_p99_ms'], 2)} ms"],
        ["GET /api/v1/jobs/ID, p50 / p99", f"{_num(r['get_job_p50_ms'], 2)} / "
                                           f"{_num(r['get_job_p99_ms'], 2)} ms "
                                           f"(goal p99 < {g['get_p99_ms']:g} ms for both: "
                                           f"{_met(g['get_met'])})"],
        ["job submit -> order over HTTP, p50 / p99",
         f"{_num(r['submit_order_p50_ms'], 2)} / {_num(r['submit_order_p99_ms'], 2)} ms "
         f"(n = {r['submit_order_n']}; goal p99 < {g['submit_p99_ms']:g} ms: "
         f"{_met(g['submit_met'])})"],
        ["dispatcher round time, alone / with event-stream clients",
         f"{_num(r['round_alone_ms'], 3)} / {_num(r['round_with_sse_ms'], 3)} ms, "
         f"{r['sse_connected']} clients (goal rise <= {100 * g['round_rise']:.0f} %: "
         f"{_met(g['round_met'])})"],
    ]
    alone, with_sse = r.get("cpu_alone_percent"), r.get("cpu_with_sse_percent")
    if alone and with_sse:
        rows.append(["CPU, % of one core, alone -> with the clients", ", ".join(
            f"{name} {_num(alone[name], 0)} -> {_num(with_sse[name], 0)}"
            for name in sorted(alone))])
    return ["Router, dispatcher, a load generator and `agvfleet api` as processes on "
            "loopback.", "", *_table(["figure", "value"], rows), ""]


def _sim(r: Record) -> list[str]:
    parts = list(r["cases"][0]["us_per_agv_tick"]) if r["cases"] else []
    measured = any(c["agvs"] == r["goal_agvs"] and c["demand_scale"] == 1.0 for c in r["cases"])
    verdict = _met(r["goal_met"]) if measured else "not measured"
    rows = []
    for c in r["cases"]:
        us = c["us_per_agv_tick"]
        rows.append([str(c["agvs"]), _num(c["demand_scale"], 2, "x"), _num(c["rtf"], 1, "x"),
                     _num(c["rtf_bare"], 1, "x"), _num(100 * c["driving_share"], 0, " %"),
                     *(_num(us[p], 1) for p in parts), _num(sum(us.values()), 1),
                     str(c["jobs_completed"]), str(c["collisions"]), str(c["stuck_events"])])
    return [f"`{r['site']}`, {r['minutes']:g} simulated minutes per run timed after "
            f"{r['warmup_minutes']} of warm-up, seed {r['seed']}. Demand above 1x is busy "
            f"demand (the plan x AGVs / 4); RTF is simulated s per wall s (bare: without "
            f"telemetry frames); the parts are us per AGV per tick.", "",
            *_table(["AGVs", "demand", "RTF", "bare", "driving", *parts, "sum", "jobs",
                     "collisions", "stuck"], rows), "",
            f"Goal >= {r['goal_rtf']:g}x real time at {r['goal_agvs']} AGVs at the site's "
            f"demand: {verdict}. DWA per AGV step: {r['dwa']}.", ""]


def _fleet(r: Record) -> list[str]:
    rows = []
    for c in r["runs"]:
        rows.append([c["site"], f"x{c['demand']:g}", str(c["agvs"]),
                     "coordinated" if c["coordination"] else "reactive",
                     _num(c["completed_per_hour"], 1), _num(c["lead_time_mean_s"], 0),
                     _num(c["lead_time_p95_s"], 0), _num(100 * c["utilisation"], 1),
                     str(c["deadlocks_unresolved"]), str(c["yields"]),
                     str(c["collisions"]), str(c["backlog"]), _num(c["real_time_factor"], 1)])
    hours = r["runs"][0]["hours"] if r["runs"] else 0
    return [f"{hours:g} simulated h per run, seed {r['runs'][0]['seed'] if r['runs'] else '-'}; "
            f"stuck: AGVs with a job and no progress for 120 s.", "",
            *_table(["site", "demand", "AGVs", "mode", "jobs/h", "lead s", "p95 lead s",
                     "utilisation %", "stuck", "yields", "collisions", "backlog", "RTF"],
                    rows), ""]


def _observers(r: Record) -> list[str]:
    rounds = len(r["rounds"])
    rows = []
    for variant, f in r["summary"].items():
        ratio = ("-" if variant == "alone" else
                 f"{f['wall_ratio_median']:.2f} ({f['wall_ratio_min']:.2f}-"
                 f"{f['wall_ratio_max']:.2f})")
        messages = [x[variant]["messages"] for x in r["rounds"]]
        taken = "-" if None in messages else f"{min(messages)}-{max(messages)}"
        rows.append([variant, f"{f['same']}/{rounds}", _num(f["wall_median_s"], 1), ratio,
                     taken])
    return [f"{rounds} rounds, each the run alone, beside the slow outsider and beside the hung "
            f"one, in a row; {r['jobs_completed']} jobs done per run, trajectory digest "
            f"`{r['trajectory_digest'][:16]}...`. Wall time: up's start to its exit.", "",
            *_table(["run", "same digest and KPIs as alone", "wall median s",
                     "wall against alone, median (min-max)", "messages the outsider took"],
                    rows), "",
            f"Goals: every run the digest and KPIs of the run alone: {_met(r['goals']['same'])}; "
            f"wall time beside an outsider within 10 % of the run alone (median): "
            f"{_met(r['goals']['wall'])}.", ""]


def _seed_text(seeds: Sequence[int]) -> str:
    """``1-5`` for a run of seeds, else ``1, 4, 7``."""
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(str(x) for x in seeds)


def _campaign(r: Record) -> list[str]:
    rows, walls = [], []
    for c in r["sizes"]:
        rows.append([str(c["agvs"]), str(len(c["seeds"])), str(c["released"]),
                     str(c["completed"]), _num(c["jobs_per_hour"], 1),
                     _num(c["lead_time_s"], 0), _num(c["lead_time_p95_s"], 0),
                     str(c["collisions"]), str(c["stuck"]), str(c["deadlocks_resolved"]),
                     "met" if c["meets_bar"] else "missed"])
        walls.append(f"{c['wall_s_per_shift'] / 60:.0f} min per shift of {c['agvs']} AGVs")
    seeds = sorted({x for c in r["sizes"] for x in c["seeds"]})
    at_once = (f", {r['workers']} shifts at once" if r.get("workers") else "")
    return [f"`{r['site']}`, {r['hours']:g} h per shift, seeds {_seed_text(seeds)}, "
            f"coordination {'on' if r['coordination'] else 'off'}, demand "
            f"x{r['demand_scale']:g}.", "",
            *_table(["AGVs", "shifts", "released", "done", "jobs/h", "lead s", "p95 lead s",
                     "collisions", "stuck", "deadlocks resolved", "bar"], rows), "",
            f"Lead s: the mean of the shifts' mean lead times; p95 lead s: the worst "
            f"shift's. Bar: no collision, no stuck AGV, every job accounted for, backlog and "
            f"lead time p95 within the site's bounds, on every shift. Wall time: "
            f"{', '.join(walls)}{at_once}.", ""]


_RENDER: dict[str, Callable[[Record], list[str]]] = {
    "planner": _planner, "dwa": _dwa, "transport": _transport, "api": _api, "sim": _sim,
    "fleet": _fleet, "campaign": _campaign, "observers": _observers}

#: What each record that is not an ``agvfleet bench`` benchmark measures.
_OTHER_DESCRIPTIONS = {
    "campaign": "a site's production plan over whole shifts, per fleet size "
                "(`agvfleet campaign`)"}


def render(records: Sequence[Record], note: str = "") -> str:
    """The whole document; ``note`` (how the machine was loaded, say) follows the machine."""
    machines: list[dict[str, Any]] = []
    for r in records:
        if r["machine"] not in machines:
            machines.append(r["machine"])
    lines = ["# Benchmarks", "",
             "Each table is one run of `agvfleet bench NAME` with the options shown, written "
             "with `--json docs/benchmarks/NAME.json`; this page is generated from those files "
             "by `python -m agvfleet.devtools.benchmarks_md docs/benchmarks --out "
             "docs/benchmarks.md` (do not edit it by hand). Sizes were kept modest so that "
             "each run takes a few minutes; the benchmarks' defaults (`agvfleet bench NAME "
             "--help`) measure more. Speed goals are printed by the benchmarks, never "
             "checked in tests.", ""]
    if len(machines) == 1:
        lines += ["## Machine", "", _machine_text(machines[0]) + ".", ""]
    else:
        lines += ["## Machines", ""]
        for i, m in enumerate(machines, 1):
            names = ", ".join(r["benchmark"] for r in records if r["machine"] == m)
            lines.append(f"{i}. {_machine_text(m)} ({names})")
        lines.append("")
    if note:
        lines += [note, ""]
    descriptions = {b.name: b.description for b in BENCHMARKS} | _OTHER_DESCRIPTIONS
    for r in records:
        name = r["benchmark"]
        lines += [f"## {name}", "", descriptions[name][0].upper() + descriptions[name][1:] + ".",
                  "", "```sh", r["command"], "```", ""]
        lines += _RENDER[name](r)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: a folder of records in, the Markdown document out."""
    parser = argparse.ArgumentParser(prog="python -m agvfleet.devtools.benchmarks_md",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, nargs="?", default=Path("docs/benchmarks"),
                        help="folder of benchmark JSON files (default docs/benchmarks)")
    parser.add_argument("--out", type=Path, default=None,
                        help="the Markdown file to write (default: print it)")
    parser.add_argument("--note", default="",
                        help="a paragraph after the machine (how loaded it was, say)")
    args = parser.parse_args(argv)
    try:
        text = render(load_records(args.folder), note=args.note)
    except ValueError as exc:
        print(f"benchmarks_md: {exc}", file=sys.stderr)
        return 1
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
