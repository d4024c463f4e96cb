# yaml-language-server: $schema=site.schema.json
# The bundled site: a sheet-fed offset print shop with four presses.
#
# Load it with `fleet.site.load_site("printing-factory")`. Units: metres,
# radians, seconds, kg. Poses are [x, y, theta]; theta is the heading the AGV
# has when docked, 0 = east, pi/2 (1.5708) = north, counter-clockwise.
# The floor plan (walls, machines, aisles) is in printing-factory-map.yaml;
# its header describes the bands, aisles and bays.
#
# Assumptions, and where the numbers come from:
# - The presses are 4-colour B1 sheet-fed offset presses (sheet 0.72 x 1.02 m)
#   fed by roll sheeters: the paper arrives as reels, and a sheeter in front of
#   the feeder cuts it into sheets in line. That is why the plan moves paper
#   rolls, not sheet piles. At an average 13,000 sheets/h on 135 g/m2 stock a
#   press uses ~1,290 kg of paper per hour, so a 250 kg (narrow) reel lasts
#   about 12 min of printing; with makeready and wash-up stops the press asks
#   for a reel every ~8 min on average over a shift (the 6-10 min range).
# - Each press delivers its printed sheets onto a pallet that is taken away
#   when the pile reaches ~2,200 sheets (~400 kg with the pallet): one pallet
#   every ~10 min per press. Printed pallets go to whichever finishing machine
#   the job needs (cutter, folder or binder, uniformly).
# - A commercial print shop runs short jobs: one makeready per press every
#   ~45 min on average, each needing a fresh plate set from the plate room.
#   Ink (cartridges on a small pallet) is topped up about once an hour.
#   Makeready waste and spoiled sheets leave each press every ~30 min.
# - Finishing turns printed pallets into finished-goods pallets (fewer: trim
#   and consolidation) at ~6/h (cutter) and ~5/h (folder, binder); the cutter
#   also fills a trim-waste bin every ~20 min. Shipping takes ~15 pallets/h
#   from the finished-goods store to the two docks, roughly what finishing
#   produces.
# - That is ~105 transports per hour in all (30 reels, 24 printed pallets,
#   5.3 plate sets, 4 ink, 8 + 3 waste, 16 finished, 15 shipping). A job is
#   ~45-50 m of driving (empty run to the pickup included) at an effective
#   ~0.7 m/s with turns and acceleration, plus two dwells of 20-45 s: about
#   2.2 min per job, so ~3.9 AGVs of work. With 8 AGVs the fleet is busy about
#   half the time (more with charging, yielding and detours): busy, not
#   saturated. With 40 AGVs the work is spread so thin that the floor, not the
#   fleet, limits throughput: the aisles and the one-lane lanes saturate.
#   `demand_scale` (or Site.with_demand_scale) runs the same plan faster.
# - Deadlines: the release time plus each generator's slack. A press must not
#   run out of paper or wait for plates, so those have the highest priority
#   and the shortest slack; waste can wait.
# - The AGVs are compact AMRs carrying a reel cradle or a pallet lift, body
#   0.8 x 0.55 m, drawn as a 0.5 m circle (circumscribed 0.49 m). They run at
#   1.5 m/s at most: in mixed traffic with people this is the usual ceiling,
#   and it keeps the braking distance (v^2 / 2a = 2.8 m at 0.4 m/s^2) inside
#   the 5 m sensor range. The rest of the dynamics are the paper's.
name: printing-factory
description: >
  Sheet-fed offset print shop, 80 x 50 m: four presses, paper-roll store, plate
  and ink rooms, cutter, folder, binder, finished-goods store, two shipping
  docks, waste baler, four chargers, 40 parking spots (+16 overflow).
map: printing-factory-map.yaml

stations:
  # ---- presses: feed at the north end (paper, plates, ink go in), delivery
  # at the south end (printed sheets and waste come out). The AGV docks 0.75 m
  # from the press face, in the 4 m wide bay between the consoles.
  - {name: P1-feed, kind: press_feed, pose: [30.0, 37.75, -1.5708], service_s: 45}
  - {name: P2-feed, kind: press_feed, pose: [40.0, 37.75, -1.5708], service_s: 45}
  - {name: P3-feed, kind: press_feed, pose: [50.0, 37.75, -1.5708], service_s: 45}
  - {name: P4-feed, kind: press_feed, pose: [60.0, 37.75, -1.5708], service_s: 45}
  - {name: P1-delivery, kind: press_delivery, pose: [30.0, 25.25, 1.5708], service_s: 30}
  - {name: P2-delivery, kind: press_delivery, pose: [40.0, 25.25, 1.5708], service_s: 30}
  - {name: P3-delivery, kind: press_delivery, pose: [50.0, 25.25, 1.5708], service_s: 30}
  - {name: P4-delivery, kind: press_delivery, pose: [60.0, 25.25, 1.5708], service_s: 30}
  # ---- north band: three pick points of the reel store, plate room, ink room
  # (at the end of a dead-end corridor)
  - {name: RS1, kind: paper_roll_store, pose: [12.0, 42.75, 1.5708], service_s: 30}
  - {name: RS2, kind: paper_roll_store, pose: [27.0, 42.75, 1.5708], service_s: 30}
  - {name: RS3, kind: paper_roll_store, pose: [42.0, 42.75, 1.5708], service_s: 30}
  - {name: PLATES, kind: plate_room, pose: [60.0, 42.75, 1.5708], service_s: 20}
  - {name: INK, kind: ink_room, pose: [72.375, 45.25, 1.5708], service_s: 20}
  # ---- finishing: input bay on the north face (from the presses), output bay
  # on the south face (to the finished-goods store and the baler)
  - {name: CUT-in, kind: cutter, pose: [28.0, 19.75, -1.5708], service_s: 30}
  - {name: CUT-out, kind: cutter, pose: [28.0, 13.25, 1.5708], service_s: 30}
  - {name: FOLD-in, kind: folder, pose: [44.0, 19.75, -1.5708], service_s: 30}
  - {name: FOLD-out, kind: folder, pose: [44.0, 13.25, 1.5708], service_s: 30}
  - {name: BIND-in, kind: binder, pose: [62.0, 19.75, -1.5708], service_s: 30}
  - {name: BIND-out, kind: binder, pose: [62.0, 13.25, 1.5708], service_s: 30}
  # ---- south band: store, docks, baler (all in bays off the south aisle)
  - {name: FG1, kind: finished_goods_store, pose: [58.0, 7.75, -1.5708], service_s: 30, capacity: 40}
  - {name: FG2, kind: finished_goods_store, pose: [63.0, 7.75, -1.5708], service_s: 30, capacity: 40}
  - {name: DOCK1, kind: shipping_dock, pose: [70.5, 7.75, -1.5708], service_s: 40}
  - {name: DOCK2, kind: shipping_dock, pose: [75.5, 7.75, -1.5708], service_s: 40}
  - {name: WASTE, kind: waste_baler, pose: [5.0, 7.75, -1.5708], service_s: 30}
  # ---- four chargers, one per bay, and the parking lot: two rows of 20 spots
  # at 1.5 m pitch (0.5 m between parked AGVs) either side of a 4.5 m lane that
  # opens to the east; the north row also opens onto the south aisle.
  - {name: C1, kind: charger, pose: [10.75, 7.75, -1.5708], capacity: 1}
  - {name: C2, kind: charger, pose: [13.75, 7.75, -1.5708], capacity: 1}
  - {name: C3, kind: charger, pose: [16.75, 7.75, -1.5708], capacity: 1}
  - {name: C4, kind: charger, pose: [19.75, 7.75, -1.5708], capacity: 1}
  - {name: PK01, kind: parking, pose: [23.25, 1.5, 1.5708]}
  - {name: PK02, kind: parking, pose: [24.75, 1.5, 1.5708]}
  - {name: PK03, kind: parking, pose: [26.25, 1.5, 1.5708]}
  - {name: PK04, kind: parking, pose: [27.75, 1.5, 1.5708]}
  - {name: PK05, kind: parking, pose: [29.25, 1.5, 1.5708]}
  - {name: PK06, kind: parking, pose: [30.75, 1.5, 1.5708]}
  - {name: PK07, kind: parking, pose: [32.25, 1.5, 1.5708]}
  - {name: PK08, kind: parking, pose: [33.75, 1.5, 1.5708]}
  - {name: PK09, kind: parking, pose: [35.25, 1.5, 1.5708]}
  - {name: PK10, kind: parking, pose: [36.75, 1.5, 1.5708]}
  - {name: PK11, kind: parking, pose: [38.25, 1.5, 1.5708]}
  - {name: PK12, kind: parking, pose: [39.75, 1.5, 1.5708]}
  - {name: PK13, kind: parking, pose: [41.25, 1.5, 1.5708]}
  - {name: PK14, kind: parking, pose: [42.75, 1.5, 1.5708]}
  - {name: PK15, kind: parking, pose: [44.25, 1.5, 1.5708]}
  - {name: PK16, kind: parking, pose: [45.75, 1.5, 1.5708]}
  - {name: PK17, kind: parking, pose: [47.25, 1.5, 1.5708]}
  - {name: PK18, kind: parking, pose: [48.75, 1.5, 1.5708]}
  - {name: PK19, kind: parking, pose: [50.25, 1.5, 1.5708]}
  - {name: PK20, kind: parking, pose: [51.75, 1.5, 1.5708]}
  - {name: PK21, kind: parking, pose: [23.25, 7.0, -1.5708]}
  - {name: PK22, kind: parking, pose: [24.75, 7.0, -1.5708]}
  - {name: PK23, kind: parking, pose: [26.25, 7.0, -1.5708]}
  - {name: PK24, kind: parking, pose: [27.75, 7.0, -1.5708]}
  - {name: PK25, kind: parking, pose: [29.25, 7.0, -1.5708]}
  - {name: PK26, kind: parking, pose: [30.75, 7.0, -1.5708]}
  - {name: PK27, kind: parking, pose: [32.25, 7.0, -1.5708]}
  - {name: PK28, kind: parking, pose: [33.75, 7.0, -1.5708]}
  - {name: PK29, kind: parking, pose: [35.25, 7.0, -1.5708]}
  - {name: PK30, kind: parking, pose: [36.75, 7.0, -1.5708]}
  - {name: PK31, kind: parking, pose: [38.25, 7.0, -1.5708]}
  - {name: PK32, kind: parking, pose: [39.75, 7.0, -1.5708]}
  - {name: PK33, kind: parking, pose: [41.25, 7.0, -1.5708]}
  - {name: PK34, kind: parking, pose: [42.75, 7.0, -1.5708]}
  - {name: PK35, kind: parking, pose: [44.25, 7.0, -1.5708]}
  - {name: PK36, kind: parking, pose: [45.75, 7.0, -1.5708]}
  - {name: PK37, kind: parking, pose: [47.25, 7.0, -1.5708]}
  - {name: PK38, kind: parking, pose: [48.75, 7.0, -1.5708]}
  - {name: PK39, kind: parking, pose: [50.25, 7.0, -1.5708]}
  - {name: PK40, kind: parking, pose: [51.75, 7.0, -1.5708]}
  # overflow parking for larger fleets (up to 56 AGVs): 16 spots in a strip
  # beside the east cross aisle, 1.5 m pitch, facing the aisle
  - {name: PK41, kind: parking, pose: [74.25, 12.75, 3.1416]}
  - {name: PK42, kind: parking, pose: [74.25, 14.25, 3.1416]}
  - {name: PK43, kind: parking, pose: [74.25, 15.75, 3.1416]}
  - {name: PK44, kind: parking, pose: [74.25, 17.25, 3.1416]}
  - {name: PK45, kind: parking, pose: [74.25, 18.75, 3.1416]}
  - {name: PK46, kind: parking, pose: [74.25, 20.25, 3.1416]}
  - {name: PK47, kind: parking, pose: [74.25, 24.75, 3.1416]}
  - {name: PK48, kind: parking, pose: [74.25, 26.25, 3.1416]}
  - {name: PK49, kind: parking, pose: [74.25, 27.75, 3.1416]}
  - {name: PK50, kind: parking, pose: [74.25, 29.25, 3.1416]}
  - {name: PK51, kind: parking, pose: [74.25, 30.75, 3.1416]}
  - {name: PK52, kind: parking, pose: [74.25, 32.25, 3.1416]}
  - {name: PK53, kind: parking, pose: [74.25, 33.75, 3.1416]}
  - {name: PK54, kind: parking, pose: [74.25, 35.25, 3.1416]}
  - {name: PK55, kind: parking, pose: [74.25, 36.75, 3.1416]}
  - {name: PK56, kind: parking, pose: [74.25, 38.25, 3.1416]}

# People walk between workstations: the operators' places at the press
# consoles (niches beside the one-lane lanes between presses), at the cutter
# and at the binder (beside the passages), and the office door in the west.
# The walkways cross the main aisles, run along their edges (0.5 m in), as
# marked pedestrian lanes do, and through the one-lane lanes: a person meets
# AGVs there, but pauses only at the ends, out of the way. Walkways that share
# an end point join. A person pauses 10-60 s at each end
# (working at the console, talking), walks at ~1.2 m/s, stops when an AGV is
# within 0.5 m ahead and turns back after waiting 10 s.
walkways:
  - {name: office-cutter, points: [[11.125, 16.5], [9.625, 16.5], [9.625, 21.5], [35.0, 21.5], [35.0, 16.5]]}
  - {name: cutter-press12, points: [[35.0, 16.5], [35.125, 22.5], [35.125, 31.75], [33.625, 31.75]]}
  - {name: press12-press23, points: [[33.625, 31.75], [35.125, 31.75], [35.125, 41.5], [45.125, 41.5], [45.125, 31.75], [43.625, 31.75]]}
  - {name: press23-press34, points: [[43.625, 31.75], [45.125, 31.75], [45.125, 39.5], [55.125, 39.5], [55.125, 31.75], [53.625, 31.75]]}
  - {name: press34-binder, points: [[53.625, 31.75], [55.125, 31.75], [55.125, 23.5], [51.0, 23.5], [51.0, 16.5]]}
  - {name: cutter-binder, points: [[35.0, 16.5], [35.0, 9.5], [51.0, 9.5], [51.0, 16.5]]}
people:
  count: 10
  speed_mps: 1.2
  speed_sd_mps: 0.1
  pause_s: [10, 60]
  radius_m: 0.3
  yield_gap_m: 0.5
  patience_s: 10

# A pallet (or a roll cart) left in a main aisle by a forklift driver or an
# operator: a few an hour, gone after ~10 min on average, never within 3 m of
# a station (so no bay mouth is blocked), 0.5 m of a walkway or 5 m of an AGV
# (it appears beyond the sensor's range, as if it had been there all along).
# One-lane lanes are not among the areas: a pallet there would close them.
# Nor does a pallet cut a station or an AGV off (passage_m): it may close a main
# aisle that has a way round, but in the dead-end west part of the north aisle
# (RS1) it leaves at least 1.6 m (the one-lane lanes' width) beside it. It
# keeps 2 m from the traffic zones (zone_clearance_m): an AGV leaving a lane
# turns out of its mouth into the aisle, and a pallet 1.5 m in front of
# lane-P3-P4's mouth held one there for two minutes.
pallets:
  rate_per_h: 4
  mean_lifetime_s: 600
  size_m: [1.2, 0.8]
  max_count: 3
  station_clearance_m: 3.0
  min_agv_distance_m: 5.0
  min_person_distance_m: 1.0
  walkway_clearance_m: 0.5
  passage_m: 1.6
  zone_clearance_m: 2.0
  areas:
    - {name: south-aisle, rect: [23.0, 9.0, 69.0, 12.0]}
    - {name: central-aisle, rect: [23.0, 21.0, 69.0, 24.0]}
    - {name: north-aisle, rect: [1.0, 39.0, 70.0, 42.0]}

fleet:
  radius_m: 0.5
  max_speed_mps: 1.5
  max_reverse_mps: 0.3
  max_yaw_rate_radps: 0.7
  max_accel_mps2: 0.4
  max_yaw_accel_radps2: 1.7
  payload_kg: 1000
  sensor_range_m: 5.0
  battery:
    # The energy model of fleet/energy.py (see its docstring for the physics):
    # a 48 V x 100 Ah = 4.8 kWh LFP pack on a ~900 kg AGV, 150 W base load,
    # 3 kW opportunity charging; go to charge below 30 %, leave at 80 %.
    # Every fifth AGV starts low (0.35) so that charging happens within the
    # first hour of a run.
    capacity_wh: 4800
    base_power_w: 150
    action_wh: 2.0
    charge_power_w: 3000
    charge_threshold_percent: 30
    resume_threshold_percent: 80
    initial_soc: 0.8
  # 50 AGVs, one per parking spot (the first 40 in the main lot, the rest in the
  # overflow strip); a run with N AGVs takes the first N.
  agvs:
    - {id: agv01, start: PK01}
    - {id: agv02, start: PK02}
    - {id: agv03, start: PK03}
    - {id: agv04, start: PK04}
    - {id: agv05, start: PK05, battery_soc: 0.35}
    - {id: agv06, start: PK06}
    - {id: agv07, start: PK07}
    - {id: agv08, start: PK08}
    - {id: agv09, start: PK09}
    - {id: agv10, start: PK10, battery_soc: 0.35}
    - {id: agv11, start: PK11}
    - {id: agv12, start: PK12}
    - {id: agv13, start: PK13}
    - {id: agv14, start: PK14}
    - {id: agv15, start: PK15, battery_soc: 0.35}
    - {id: agv16, start: PK16}
    - {id: agv17, start: PK17}
    - {id: agv18, start: PK18}
    - {id: agv19, start: PK19}
    - {id: agv20, start: PK20, battery_soc: 0.35}
    - {id: agv21, start: PK21}
    - {id: agv22, start: PK22}
    - {id: agv23, start: PK23}
    - {id: agv24, start: PK24}
    - {id: agv25, start: PK25, battery_soc: 0.35}
    - {id: agv26, start: PK26}
    - {id: agv27, start: PK27}
    - {id: agv28, start: PK28}
    - {id: agv29, start: PK29}
    - {id: agv30, start: PK30, battery_soc: 0.35}
    - {id: agv31, start: PK31}
    - {id: agv32, start: PK32}
    - {id: agv33, start: PK33}
    - {id: agv34, start: PK34}
    - {id: agv35, start: PK35, battery_soc: 0.35}
    - {id: agv36, start: PK36}
    - {id: agv37, start: PK37}
    - {id: agv38, start: PK38}
    - {id: agv39, start: PK39}
    - {id: agv40, start: PK40, battery_soc: 0.35}
    - {id: agv41, start: PK41}
    - {id: agv42, start: PK42}
    - {id: agv43, start: PK43}
    - {id: agv44, start: PK44}
    - {id: agv45, start: PK45, battery_soc: 0.35}
    - {id: agv46, start: PK46}
    - {id: agv47, start: PK47}
    - {id: agv48, start: PK48}
    - {id: agv49, start: PK49}
    - {id: agv50, start: PK50, battery_soc: 0.35}

# The production plan. Periods are means over a shift; jitter is uniform
# +-jitter_s around each planned release; the first release of each generator
# falls at a random phase within its first period (seeded), so the presses do
# not all call at once. Priority 0-10, higher first.
production:
  # paper reels: store -> press feed, every 8 min per press (see above)
  - {name: roll-P1, kind: paper_roll, pickup: [RS1, RS2, RS3], dropoff: P1-feed, period_s: 480, jitter_s: 90, priority: 8, deadline_slack_s: 480, mass_kg: 250}
  - {name: roll-P2, kind: paper_roll, pickup: [RS1, RS2, RS3], dropoff: P2-feed, period_s: 480, jitter_s: 90, priority: 8, deadline_slack_s: 480, mass_kg: 250}
  - {name: roll-P3, kind: paper_roll, pickup: [RS1, RS2, RS3], dropoff: P3-feed, period_s: 480, jitter_s: 90, priority: 8, deadline_slack_s: 480, mass_kg: 250}
  - {name: roll-P4, kind: paper_roll, pickup: [RS1, RS2, RS3], dropoff: P4-feed, period_s: 480, jitter_s: 90, priority: 8, deadline_slack_s: 480, mass_kg: 250}
  # printed pallets: press delivery -> finishing input, every 10 min per press
  - {name: sheets-P1, kind: printed_sheets, pickup: P1-delivery, dropoff: [CUT-in, FOLD-in, BIND-in], period_s: 600, jitter_s: 120, priority: 6, deadline_slack_s: 900, mass_kg: 400}
  - {name: sheets-P2, kind: printed_sheets, pickup: P2-delivery, dropoff: [CUT-in, FOLD-in, BIND-in], period_s: 600, jitter_s: 120, priority: 6, deadline_slack_s: 900, mass_kg: 400}
  - {name: sheets-P3, kind: printed_sheets, pickup: P3-delivery, dropoff: [CUT-in, FOLD-in, BIND-in], period_s: 600, jitter_s: 120, priority: 6, deadline_slack_s: 900, mass_kg: 400}
  - {name: sheets-P4, kind: printed_sheets, pickup: P4-delivery, dropoff: [CUT-in, FOLD-in, BIND-in], period_s: 600, jitter_s: 120, priority: 6, deadline_slack_s: 900, mass_kg: 400}
  # plate sets at each makeready: plate room -> press feed, every ~45 min per press
  - {name: plates-P1, kind: plates, pickup: PLATES, dropoff: P1-feed, period_s: 2700, jitter_s: 900, priority: 9, deadline_slack_s: 900, mass_kg: 15}
  - {name: plates-P2, kind: plates, pickup: PLATES, dropoff: P2-feed, period_s: 2700, jitter_s: 900, priority: 9, deadline_slack_s: 900, mass_kg: 15}
  - {name: plates-P3, kind: plates, pickup: PLATES, dropoff: P3-feed, period_s: 2700, jitter_s: 900, priority: 9, deadline_slack_s: 900, mass_kg: 15}
  - {name: plates-P4, kind: plates, pickup: PLATES, dropoff: P4-feed, period_s: 2700, jitter_s: 900, priority: 9, deadline_slack_s: 900, mass_kg: 15}
  # ink: ink room -> press feed, about hourly per press (Poisson: refills follow ink use, not a clock)
  - {name: ink-P1, kind: ink, pickup: INK, dropoff: P1-feed, rate_per_h: 1.0, priority: 5, deadline_slack_s: 1800, mass_kg: 60}
  - {name: ink-P2, kind: ink, pickup: INK, dropoff: P2-feed, rate_per_h: 1.0, priority: 5, deadline_slack_s: 1800, mass_kg: 60}
  - {name: ink-P3, kind: ink, pickup: INK, dropoff: P3-feed, rate_per_h: 1.0, priority: 5, deadline_slack_s: 1800, mass_kg: 60}
  - {name: ink-P4, kind: ink, pickup: INK, dropoff: P4-feed, rate_per_h: 1.0, priority: 5, deadline_slack_s: 1800, mass_kg: 60}
  # makeready waste and spoils: press delivery -> baler, every ~30 min per press
  - {name: waste-P1, kind: waste, pickup: P1-delivery, dropoff: WASTE, period_s: 1800, jitter_s: 600, priority: 3, deadline_slack_s: 3600, mass_kg: 150}
  - {name: waste-P2, kind: waste, pickup: P2-delivery, dropoff: WASTE, period_s: 1800, jitter_s: 600, priority: 3, deadline_slack_s: 3600, mass_kg: 150}
  - {name: waste-P3, kind: waste, pickup: P3-delivery, dropoff: WASTE, period_s: 1800, jitter_s: 600, priority: 3, deadline_slack_s: 3600, mass_kg: 150}
  - {name: waste-P4, kind: waste, pickup: P4-delivery, dropoff: WASTE, period_s: 1800, jitter_s: 600, priority: 3, deadline_slack_s: 3600, mass_kg: 150}
  # finished goods: finishing output -> finished-goods store
  - {name: finished-cutter, kind: finished_goods, pickup: CUT-out, dropoff: [FG1, FG2], period_s: 600, jitter_s: 120, priority: 4, deadline_slack_s: 1800, mass_kg: 500}
  - {name: finished-folder, kind: finished_goods, pickup: FOLD-out, dropoff: [FG1, FG2], period_s: 720, jitter_s: 150, priority: 4, deadline_slack_s: 1800, mass_kg: 450}
  - {name: finished-binder, kind: finished_goods, pickup: BIND-out, dropoff: [FG1, FG2], period_s: 720, jitter_s: 150, priority: 4, deadline_slack_s: 1800, mass_kg: 450}
  # trim waste from the cutter
  - {name: waste-cutter, kind: waste, pickup: CUT-out, dropoff: WASTE, period_s: 1200, jitter_s: 300, priority: 3, deadline_slack_s: 3600, mass_kg: 120}
  # shipping: finished-goods store -> docks, ~15 pallets/h (Poisson: trucks come when they come)
  - {name: shipping, kind: shipping, pickup: [FG1, FG2], dropoff: [DOCK1, DOCK2], rate_per_h: 15, priority: 5, deadline_slack_s: 1800, mass_kg: 600}
demand_scale: 1.0

# When a fleet carries this plan (agvfleet campaign --check, agvfleet size), besides no
# collision, no stuck AGV and every job accounted for: the jobs open at the shift's end
# are under backlog_h hours of the fleet's work at the rate it finished jobs (a fleet that
# keeps up finishes them as fast as the plan releases them: one hour of demand), and the
# 95th percentile of the lead times of the jobs done (release to drop-off) is under
# lead_time_p95_s. These are the defaults; half an hour is the deadline slack of the
# finished-goods, ink and shipping jobs.
carries_plan: {backlog_h: 1.0, lead_time_p95_s: 1800}

# Traffic zones, for coordination; the simulator does not use them.
# The three lanes between the presses and the west lane are one-lane aisles
# used in both directions: same_direction lets a convoy through and keeps
# opposing traffic out. The ink corridor is a dead end: one AGV at a time.
# The two crossings of the cross aisles with the central aisle are the
# busiest four-way intersections.
zones:
  - {name: lane-P1-P2, kind: same_direction, rect: [34.25, 24.0, 36.0, 39.0]}
  - {name: lane-P2-P3, kind: same_direction, rect: [44.25, 24.0, 46.0, 39.0]}
  - {name: lane-P3-P4, kind: same_direction, rect: [54.25, 24.0, 56.0, 39.0]}
  - {name: lane-west, kind: same_direction, rect: [8.75, 12.0, 10.5, 21.0]}
  - {name: ink-corridor, kind: single_vehicle, rect: [71.5, 42.0, 73.25, 46.0]}
  - {name: crossing-west, kind: single_vehicle, rect: [19.0, 21.0, 22.0, 24.0]}
  - {name: crossing-east, kind: single_vehicle, rect: [70.0, 21.0, 73.0, 24.0]}
