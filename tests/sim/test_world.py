"""The world: stepping, bumpers, people, pallets, the agents' map, releases, errors."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fleet.site import Site, site_from_data
from planner.grid import FREE
from planner.maps import load_map
from sim.collisions import ContactKind
from sim.pallets import PalletConfig, PalletField
from sim.people import Crowd, CrowdConfig, WalkwayNetwork
from sim.production import ProductionPlan
from sim.sensor import SensedKind
from sim.world import World, WorldConfig
from tests.sim.conftest import bundled_data, bundled_variant, room_site


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.hypot(*(p - (a + t[:, None] * ab)).T)


def _walkway_distance(site: Site, xy: np.ndarray) -> np.ndarray:
    d = np.full(len(xy), np.inf)
    for line in site.walkway_lines():
        for a, b in itertools.pairwise(line):
            d = np.minimum(d, _seg_dist(xy, a, b))
    return d


def test_observations_follow_the_commands_within_limits() -> None:
    world = World(room_site(), agvs=["a1"])
    obs = world.reset(seed=0)
    assert obs.t == 0.0 and obs.agvs["a1"].pose == (3.0, 2.0, 0.0)
    for _ in range(10):
        obs = world.step({"a1": (5.0, 0.0)})
    # 0.4 m/s^2 from rest: 0.04 m/s more per step; distance 0.1 * sum(0.04 k), k = 1..10
    a1 = obs.agvs["a1"]
    assert a1.velocity == pytest.approx((0.4, 0.0))
    assert a1.pose[0] == pytest.approx(3.0 + 0.1 * 0.04 * 55)
    assert obs.t == pytest.approx(1.0) and obs.tick == 10
    st = world.state()
    assert st.agv_pose[0].tolist() == list(a1.pose)
    assert st.odometer_m[0] == pytest.approx(0.22)
    # no command: the AGV brakes at the acceleration limit
    obs = world.step({})
    assert obs.agvs["a1"].velocity[0] == pytest.approx(0.36)


def test_a_bumper_stops_an_agv_at_the_wall_and_counts_one_contact() -> None:
    world = World(room_site(fleet={"agvs": [{"id": "a1", "start": [3.0, 2.0, math.pi]}]}))
    world.reset(seed=0)
    # drive west from x = 3 into the map edge at x = 0 and keep pushing
    events = []
    for _ in range(200):
        obs = world.step({"a1": (1.0, 0.0)})
        events += obs.collisions
    x = obs.agvs["a1"].pose[0]
    assert len(events) == 1 and events[0].kind is ContactKind.WALL and events[0].other == "wall"
    assert events[0].agv_id == "a1" and events[0].x == pytest.approx(0.0)
    # it stopped where it first touched: no deeper than one step's travel into the wall
    assert 0.5 - 1.0 * 0.1 <= x <= 0.5 + 1e-9
    assert obs.agvs["a1"].bumper
    # turning away and driving off is allowed (slowly: the bumper holds the speed down)
    for _ in range(400):
        if abs(obs.agvs["a1"].pose[2]) < 0.2:
            break
        obs = world.step({"a1": (0.0, 0.7)})
    assert abs(obs.agvs["a1"].pose[2]) < 0.2
    for _ in range(40):
        obs = world.step({"a1": (1.0, 0.0)})
    assert obs.agvs["a1"].pose[0] > x + 0.3 and not obs.agvs["a1"].bumper


def test_agvs_sense_each_other_but_never_themselves() -> None:
    world = World(room_site())
    obs = world.reset(seed=0)
    a1 = obs.agvs["a1"].sensed
    agv_pts = a1.xy[a1.kind == SensedKind.AGV].tolist()
    assert agv_pts == [[6.0, 2.0], [3.0, 7.0]]
    assert np.all(a1.radius[a1.kind == SensedKind.AGV] == 0.5)


def test_people_stay_on_walkways_and_out_of_the_agents_map(factory: Site) -> None:
    world = World(factory, agvs=8)
    world.reset(seed=3)
    grid_before = world.static_grid.cells.copy()
    moved = np.zeros(factory.spec.people.count, bool)
    first = world.state().person_xy.copy()
    for _ in range(1200):
        world.step({})
        st = world.state()
        assert np.all(_walkway_distance(factory, st.person_xy) < 1e-9)
        cells = [world.static_grid.world_to_cell(x, y) for x, y in st.person_xy]
        assert all(world.static_grid.cells[cy, cx] == FREE for cx, cy in cells)
        speeds = np.hypot(*st.person_vel.T)
        assert np.all((speeds == 0) | (np.abs(speeds - 1.2) < 0.5))
        moved |= np.hypot(*(st.person_xy - first).T) > 1.0
    assert moved.all()          # everyone walked somewhere in two minutes
    assert np.array_equal(world.static_grid.cells, grid_before)


def test_the_agents_map_is_the_static_map_file(factory: Site) -> None:
    world = World(factory, agvs=2)
    world.reset(seed=1)
    from_file = load_map(factory.spec.map.path and
                         f"{factory.source.rsplit('/', 1)[0]}/{factory.spec.map.path}")
    assert world.static_grid is factory.grid
    assert np.array_equal(world.static_grid.cells, from_file.cells)


def test_pallets_appear_in_their_areas_never_on_stations_nor_in_the_map() -> None:
    data = bundled_data()
    data["pallets"].update(rate_per_h=720.0, mean_lifetime_s=60.0, max_count=6)
    site = bundled_variant(data)
    world = World(site, agvs=8)
    world.reset(seed=5)
    stations = np.array([s.pose.xy() for s in site.stations])
    areas = [a.rect for a in site.spec.pallets.areas]
    clearance = site.spec.pallets.station_clearance_m
    zones = np.array([[*z.vertices().min(axis=0), *z.vertices().max(axis=0)]
                      for z in site.spec.zones])
    assert site.spec.pallets.zone_clearance_m > 0 and len(zones)
    seen: set[str] = set()
    for _ in range(3000):
        world.step({})
        st = world.state()
        for pid, (x0, y0, x1, y1) in zip(st.pallet_ids, st.pallet_rects.tolist(), strict=True):
            if pid in seen:
                continue       # pallets do not move: check each once, when it appears
            seen.add(pid)
            assert any(a[0] <= x0 and x1 <= a[2] and a[1] <= y0 and y1 <= a[3] for a in areas)
            gx = np.maximum(np.maximum(x0 - stations[:, 0], stations[:, 0] - x1), 0)
            gy = np.maximum(np.maximum(y0 - stations[:, 1], stations[:, 1] - y1), 0)
            assert np.all(np.hypot(gx, gy) >= clearance)
            # nor in front of a lane's mouth, nor at a crossing
            zx = np.maximum(np.maximum(x0 - zones[:, 2], zones[:, 0] - x1), 0)
            zy = np.maximum(np.maximum(y0 - zones[:, 3], zones[:, 1] - y1), 0)
            assert np.all(np.hypot(zx, zy) >= site.spec.pallets.zone_clearance_m)
            # the AGVs stand still, so every pallet is as far from them as when it appeared
            ax, ay = st.agv_pose[:, 0], st.agv_pose[:, 1]
            ag = np.hypot(np.maximum(np.maximum(x0 - ax, ax - x1), 0),
                          np.maximum(np.maximum(y0 - ay, ay - y1), 0)) - st.agv_radius
            assert np.all(ag >= site.spec.pallets.min_agv_distance_m)
            for x in np.linspace(x0, x1, 7):
                for y in np.linspace(y0, y1, 5):
                    cx, cy = world.static_grid.world_to_cell(x, y)
                    assert world.static_grid.cells[cy, cx] == FREE
        assert len(st.pallet_ids) <= 6
    assert len(seen) > 10                      # they came and went
    assert np.array_equal(world.static_grid.cells, site.grid.cells)
    # and the AGVs see them
    obs = world.step({})
    assert world.state().pallet_rects.shape[1] == 4
    assert obs.tick == 3001


def test_adding_an_agv_leaves_peoples_walks_alone(factory: Site) -> None:
    tracks = []
    for n in (2, 3):
        world = World(factory, agvs=n)
        world.reset(seed=11)
        track = []
        for _ in range(600):
            world.step({})
            track.append(world.state().person_xy)
        tracks.append(np.array(track))
    assert np.array_equal(tracks[0], tracks[1])


def test_releases_follow_the_production_plan() -> None:
    site = room_site()
    for scale, expect in ((1.0, 60), (2.0, 120)):
        plan = ProductionPlan(site.spec.production, scale, np.random.SeedSequence(2))
        releases = [r for t in range(1, 3601) for r in plan.due(float(t))]
        assert abs(len(releases) - expect) <= 1
        assert len({r.client_id for r in releases}) == len(releases)
        assert all(r.pickup == "A" and r.dropoff == "B" for r in releases)
        assert all(r.deadline_t == r.release_t + 120 for r in releases)
        times = [r.release_t for r in releases]
        assert np.diff(times) == pytest.approx(np.full(len(times) - 1, 60.0 / scale))
    # the world hands them out in the step whose time first reaches them
    world = World(site.with_demand_scale(10.0), agvs=1)
    world.reset(seed=2)
    got = []
    for _ in range(600):
        obs = world.step({})
        got += [(obs.t, r.release_t) for r in obs.releases]
    assert len(got) >= 9
    assert all(r <= t < r + world.dt + 1e-9 for t, r in got)


def test_poisson_generators_release_at_their_rate(factory: Site) -> None:
    ship = [g for g in factory.spec.production if g.rate_per_h is not None]
    plan = ProductionPlan(ship, 1.0, np.random.SeedSequence(9))
    hours = 20
    n = len(plan.due(hours * 3600.0))
    expect = hours * sum(g.rate_per_h or 0.0 for g in ship)
    assert abs(n - expect) < 4 * math.sqrt(expect)


def test_bad_commands_and_use_before_reset_are_named_errors() -> None:
    world = World(room_site())
    with pytest.raises(RuntimeError, match="reset"):
        world.step({})
    world.reset(seed=0)
    with pytest.raises(ValueError, match="'zz'"):
        world.step({"zz": (0.0, 0.0)})
    with pytest.raises(ValueError, match="a2"):
        world.step({"a2": (math.nan, 0.0)})
    with pytest.raises(ValueError, match="seed"):
        world.reset(seed=-1)
    with pytest.raises(ValueError, match="cannot run 4"):
        World(room_site(), agvs=4)
    with pytest.raises(ValueError, match="no AGV"):
        World(room_site(), agvs=["a9"])
    with pytest.raises(ValueError, match="dt"):
        WorldConfig(dt=0.0)
    ended = World(room_site(), config=WorldConfig(max_time_s=0.2))
    ended.reset(seed=0)
    ended.step({})
    ended.step({})
    with pytest.raises(RuntimeError, match="end time"):
        ended.step({})


def test_a_person_stops_for_an_agv_on_the_walkway_and_turns_back() -> None:
    # one person, one AGV parked on the walkway's first leg at x = 10
    site = room_site(people={"count": 1, "pause_s": [1.0, 1.0], "patience_s": 5.0},
                     fleet={"agvs": [{"id": "a1", "start": [10.0, 9.0, 0.0]}]})
    world = World(site)
    world.reset(seed=4)
    stopped_at: list[float] = []
    gaps = []
    for _ in range(3000):
        st = world.step({}).state
        gap = float(np.hypot(*(st.person_xy[0] - [10.0, 9.0]))) - 0.5 - 0.3
        gaps.append(gap)
        if np.all(st.person_vel[0] == 0) and gap < 0.6:
            stopped_at.append(gap)
    assert world.collisions == []
    assert min(gaps) > 0.0
    assert world.min_person_separation_m == pytest.approx(min(gaps))
    # it came up to the AGV, waited within the yield gap, and went away again
    assert stopped_at and max(stopped_at) < 0.6
    assert gaps[-1] > 1.0 or max(gaps[-600:]) > 1.0


def test_a_person_between_two_waiting_agvs_walks_past_the_one_beside_the_way() -> None:
    # a straight walkway along y = 0; the person at x = 5 walking east; an AGV across the
    # way 0.2 m behind-west (x 4) and one beside it ahead-east, 0.25 m off the line of the
    # way (edge to edge): each stops the person, who would stand between them for ever
    net = WalkwayNetwork.build([np.array([[0.0, 0.0], [10.0, 0.0]])])
    crowd = Crowd(net, CrowdConfig(count=1, pause_s=(1.0, 1.0), patience_s=2.0),
                  np.random.SeedSequence(0))
    east = int(np.flatnonzero(net.seg_u[:, 0] > 0)[0])
    crowd.seg[0], crowd.route[0], crowd.s[0] = east, net.seg_route[east], 5.0
    agv_xy, agv_r = np.array([[5.6, 1.05], [4.0, 0.0]]), np.array([0.5, 0.5])
    xs, gaps = [], []
    for _ in range(300):                       # 30 s
        crowd.step(0.1, agv_xy, agv_r)
        xs.append(float(crowd.xy[0, 0]))
        gaps.append(float(np.min(np.hypot(*(agv_xy - crowd.xy[0]).T) - agv_r)) - 0.3)
    assert max(xs) > 7.0                        # walked past the AGV beside the way
    assert min(gaps) >= 0.2 - 1e-9              # with the squeeze gap to spare, no less
    # without the squeeze (no room to spare is enough) the person stands between them
    strict = Crowd(net, CrowdConfig(count=1, pause_s=(1.0, 1.0), patience_s=2.0,
                                    squeeze_gap_m=2.0), np.random.SeedSequence(0))
    strict.seg[0], strict.route[0], strict.s[0] = east, net.seg_route[east], 5.0
    for _ in range(300):
        strict.step(0.1, agv_xy, agv_r)
        assert 4.0 < float(strict.xy[0, 0]) < 5.6


def test_a_pallet_put_down_by_hand_is_sensed_bumped_and_gone_on_time() -> None:
    world = World(room_site(fleet={"agvs": [{"id": "a1", "start": [3.0, 2.0, 0.0]}]}))
    world.reset(seed=0)
    pid = world.pallets.place((4.0, 1.5, 4.8, 2.7), until=30.0)
    obs = world.step({"a1": (0.0, 0.0)})
    seen = obs.agvs["a1"].sensed
    assert np.any(seen.kind == SensedKind.PALLET)
    assert pid in world.state().pallet_ids
    events = []
    for _ in range(100):                      # 10 s east, straight into it
        obs = world.step({"a1": (0.5, 0.0)})
        events += obs.collisions
    assert [e.kind for e in events] == [ContactKind.PALLET] and events[0].other == pid
    assert obs.agvs["a1"].bumper
    while world.t < 30.0 + 0.15:
        world.step({"a1": (0.0, 0.0)})
    assert pid not in world.state().pallet_ids
    with pytest.raises(ValueError, match="x0 < x1"):
        world.pallets.place((5.0, 1.0, 4.0, 2.0), until=60.0)


def _dead_end_pallets(passage_m: float) -> list[tuple[float, float, float, float]]:
    """Pallets placed over 2 simulated hours in and around a 3 m wide dead end (walls at
    x 2.5-2.75 and 5.75-6.0 north of y 5, its station A at the end) with ``passage_m``."""
    site = site_from_data({
        "name": "dead-end",
        "map": {"resolution": 0.25, "size_m": [20.0, 12.0],
                "obstacles": [[2.5, 5.0, 2.75, 12.0], [5.75, 5.0, 6.0, 12.0]]},
        "stations": [{"name": "A", "kind": "paper_roll_store", "pose": [4.25, 11.0, 1.5708]},
                     {"name": "B", "kind": "press_feed", "pose": [15.0, 2.0, 0.0]}],
        "fleet": {"agvs": [{"id": "v1", "start": [10.0, 3.0, 0.0]}]},
    }, source="<dead-end>")
    config = PalletConfig(rate_per_h=600.0, mean_lifetime_s=5.0, max_count=1,
                          areas=((2.75, 6.0, 5.75, 10.0), (8.0, 5.0, 18.0, 11.0)),
                          station_clearance_m=0.5, passage_m=passage_m)
    field_ = PalletField(config, site.grid, np.array([[4.25, 11.0], [15.0, 2.0]]), [],
                         np.random.SeedSequence(3))
    seen: dict[str, tuple[float, float, float, float]] = {}
    for k in range(7200):
        field_.step(float(k), np.array([[10.0, 3.0]]), np.array([0.5]), np.zeros((0, 2)))
        seen.update(zip(field_.ids, map(tuple, field_.rects.tolist()), strict=True))
    return list(seen.values())


def test_a_pallet_never_cuts_a_station_off_but_may_close_a_way_with_a_way_round() -> None:
    # the widest gap a pallet in the dead end leaves between itself and a wall (m)
    def gap(rect: tuple[float, float, float, float]) -> float:
        return max(rect[0] - 2.75, 5.75 - rect[2])

    cut = [r for r in _dead_end_pallets(0.0) if r[2] < 6.0]
    assert min(map(gap, cut)) < 1.2          # without the rule pallets close the dead end
    ruled = _dead_end_pallets(1.6)
    inside = [r for r in ruled if r[2] < 6.0]
    outside = [r for r in ruled if r[0] > 6.0]
    assert inside and outside
    # a cell of rounding: the rule counts every cell the pallet touches as blocked
    assert min(map(gap, inside)) >= 1.6 - 0.25
    # in the open the rule takes nothing away: pallets lie anywhere in the area
    assert min(r[0] for r in outside) < 9.0 and max(r[2] for r in outside) > 17.0


def test_the_passage_rule_needs_a_width_of_zero_or_more() -> None:
    data = bundled_data()
    data["pallets"]["passage_m"] = -1.0
    with pytest.raises(ValueError, match=r"pallets\.passage_m"):
        bundled_variant(data)
