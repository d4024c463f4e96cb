"""``agvfleet bench dwa``: one DWA control step, compiled pass against a per-trajectory loop.

Both peers run the same algorithm (:func:`planner.dwa.dwa_step` and
:func:`planner.dwa_reference.dwa_step_loop`) on the same states, in one run:
the paper's dynamics and weights on a 20 x 20 workshop grid (1 m cells), with
0 and with 10 moving obstacles around the AGV. The figures are the median time
per control step; the speed goals are printed beside them, never asserted in
tests. The fleet simulator runs one step per AGV every 0.1 s: 20 AGVs at 60x
real time leave about 80 us per AGV per step for everything.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from agvfleet.bench.jsonout import add_json_argument, write_json
from planner.dwa import DwaConfig, DwaMap, Obstacles, dwa_step, refine_grid
from planner.dwa_reference import dwa_step_loop
from planner.grid import GridMap

__all__ = ["NAME", "Case", "add_arguments", "bench_map", "figures", "run", "run_bench"]

NAME = "dwa"
DESCRIPTION = "one DWA control step: compiled pass vs per-trajectory Python loop"

GOAL_SPEEDUP = 100.0
GOAL_STEP_US = 100.0


@dataclass(frozen=True)
class Case:
    """One benchmark row: per-step medians (us) of both peers and their agreement."""

    name: str
    compiled_us: float
    loop_us: float
    agree: int
    states: int

    @property
    def speedup(self) -> float:
        """How many times faster the compiled pass is."""
        return self.loop_us / self.compiled_us


def bench_map() -> GridMap:
    """A 20 x 20 workshop grid at 1 m: outer walls and machine blocks (fixed, no seed)."""
    blocked = np.zeros((20, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    for x0, y0, w, h in ((3, 3, 3, 2), (9, 2, 2, 5), (14, 4, 3, 3), (4, 9, 4, 2),
                         (12, 10, 2, 4), (3, 14, 3, 3), (9, 15, 4, 2), (15, 14, 2, 3)):
        blocked[y0:y0 + h, x0:x0 + w] = True
    return GridMap.from_blocked(blocked, resolution=1.0, name="bench-workshop-20")


def _states(grid: GridMap, rng: np.random.Generator, n: int, movers: int,
            cfg: DwaConfig) -> list[tuple[tuple[float, float, float], tuple[float, float],
                                          tuple[float, float], Obstacles]]:
    free = np.argwhere(grid.clearance > cfg.robot_radius + 0.2)
    out = []
    for _ in range(n):
        y, x = free[rng.integers(len(free))]
        pose = (float(x) + 0.5, float(y) + 0.5, float(rng.uniform(-np.pi, np.pi)))
        vel = (float(rng.uniform(0.0, cfg.max_speed)), float(rng.uniform(-0.5, 0.5)))
        target = (float(rng.uniform(1.0, 19.0)), float(rng.uniform(1.0, 19.0)))
        # movers 2 to 6 m around the AGV, 0.3 to 1.2 m/s: all of them within reach
        ang = rng.uniform(-np.pi, np.pi, movers)
        dist = rng.uniform(2.0, 6.0, movers)
        xy = np.column_stack([pose[0] + dist * np.cos(ang), pose[1] + dist * np.sin(ang)])
        head = rng.uniform(-np.pi, np.pi, movers)
        speed = rng.uniform(0.3, 1.2, movers)
        vxy = np.column_stack([speed * np.cos(head), speed * np.sin(head)])
        out.append((pose, vel, target, Obstacles.from_points(xy, velocities=vxy, radii=0.3)))
    return out


def _median_us(fn: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def run_bench(*, states: int = 40, repeats: int = 200, loop_repeats: int = 3,
              seed: int = 1, mode: str = "improved") -> tuple[DwaConfig, list[Case]]:
    """Time both peers on ``states`` random states with 0 and 10 moving obstacles."""
    cfg = DwaConfig(mode=mode)  # type: ignore[arg-type]
    grid = bench_map()
    local = DwaMap.from_grid(grid)
    # both peers read the same refined clearance field, prepared once outside the timing
    fine = refine_grid(grid)
    rng = np.random.default_rng(seed)
    cases = []
    for movers in (0, 10):
        batch = _states(grid, rng, states, movers, cfg)
        dwa_step(local, *batch[0], config=cfg)  # compile before timing
        fast, slow, agree = [], [], 0
        for pose, vel, target, obs in batch:
            def compiled(pose=pose, vel=vel, target=target, obs=obs) -> None:  # type: ignore[no-untyped-def]
                dwa_step(local, pose, vel, target, obs, config=cfg)

            def loop(pose=pose, vel=vel, target=target, obs=obs) -> None:  # type: ignore[no-untyped-def]
                dwa_step_loop(fine, pose, vel, target, obs, config=cfg)

            fast.append(_median_us(compiled, repeats))
            slow.append(_median_us(loop, loop_repeats))
            a = dwa_step(local, pose, vel, target, obs, config=cfg)
            b = dwa_step_loop(fine, pose, vel, target, obs, config=cfg)
            agree += int((a.stopped and b.v is None) or (a.v, a.w) == (b.v, b.w))
        cases.append(Case(f"{movers} moving obstacles", statistics.median(fast),
                          statistics.median(slow), agree, states))
    return cfg, cases


def report(cfg: DwaConfig, cases: list[Case], out: TextIO) -> bool:
    """Print the table and the goals; returns whether both goals are met."""
    print(f"agvfleet bench dwa: one {cfg.mode} DWA control step on a 20 x 20 grid (1 m), "
          f"paper parameters (v <= {cfg.max_speed} m/s, |w| <= {cfg.max_yaw_rate} rad/s, "
          f"{cfg.max_accel} m/s^2, {cfg.max_yaw_accel} rad/s^2, horizon {cfg.predict_time} s)",
          file=out)
    print(f"samples: {cfg.v_samples} v x {cfg.w_samples} w = {cfg.samples} (v, w) candidates "
          f"per step, {cfg.rollout_steps} rollout steps of {cfg.rollout_dt} s each "
          f"({cfg.samples * cfg.rollout_steps} poses checked per step)", file=out)
    print(f"{'case':<22}{'compiled us/step':>18}{'loop us/step':>15}{'speed-up':>10}"
          f"{'same command':>14}", file=out)
    for c in cases:
        print(f"{c.name:<22}{c.compiled_us:>18.1f}{c.loop_us:>15.0f}{c.speedup:>9.0f}x"
              f"{c.agree:>8}/{c.states}", file=out)
    worst = min(c.speedup for c in cases)
    ten = next(c for c in cases if c.name.startswith("10"))
    ok_speed = worst >= GOAL_SPEEDUP
    ok_time = ten.compiled_us <= GOAL_STEP_US
    print(f"goal >= {GOAL_SPEEDUP:.0f}x faster than the loop: "
          f"{'met' if ok_speed else 'MISSED'} (worst {worst:.0f}x)", file=out)
    print(f"goal <= {GOAL_STEP_US:.0f} us per step with 10 moving obstacles: "
          f"{'met' if ok_time else 'MISSED'} ({ten.compiled_us:.1f} us)", file=out)
    print("loop = planner.dwa_reference.dwa_step_loop, the same algorithm one trajectory at "
          "a time in Python; figures are medians over states of per-state medians", file=out)
    return ok_speed and ok_time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``agvfleet bench dwa``."""
    parser.add_argument("--states", type=int, default=40, help="random states per case")
    parser.add_argument("--repeats", type=int, default=200,
                        help="timed calls per state (compiled)")
    parser.add_argument("--loop-repeats", type=int, default=3,
                        help="timed calls per state (loop)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--mode", choices=("improved", "classic"), default="improved")
    add_json_argument(parser)


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Run the benchmark from parsed options; exit status 0 (goals are reported, not enforced)."""
    if args.states < 1 or args.repeats < 1 or args.loop_repeats < 1:
        raise ValueError("--states, --repeats and --loop-repeats must be >= 1")
    cfg, cases = run_bench(states=args.states, repeats=args.repeats,
                           loop_repeats=args.loop_repeats, seed=args.seed, mode=args.mode)
    report(cfg, cases, out)
    if args.json is not None:
        write_json(args.json, NAME, args, figures(cfg, cases))
    return 0


def figures(cfg: DwaConfig, cases: list[Case]) -> dict[str, object]:
    """The printed figures as a JSON-ready mapping (times in us)."""
    worst = min(c.speedup for c in cases)
    ten = next(c for c in cases if c.name.startswith("10"))
    return {
        "mode": cfg.mode, "samples": cfg.samples, "rollout_steps": cfg.rollout_steps,
        "rollout_dt_s": cfg.rollout_dt,
        "cases": [{"name": c.name, "compiled_us": c.compiled_us, "loop_us": c.loop_us,
                   "speedup": c.speedup, "same_command": c.agree, "states": c.states}
                  for c in cases],
        "goals": {"speedup": GOAL_SPEEDUP, "speedup_met": worst >= GOAL_SPEEDUP,
                  "step_us": GOAL_STEP_US, "step_met": ten.compiled_us <= GOAL_STEP_US},
    }


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m agvfleet.bench.dwa", description=DESCRIPTION)
    add_arguments(p)
    sys.exit(run(p.parse_args()))
