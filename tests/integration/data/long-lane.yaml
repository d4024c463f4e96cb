# A 60 m hall whose east end is reached through a 10 m one-lane aisle (1.75 m of free
# floor), for the network fault tests (tests/integration/test_runtime_network.py): AGV a
# starts beside W, more than its traffic route (25 m) away from the aisle, so that it asks
# for the aisle's lease only on its way, after its order has arrived.
name: long-lane
map:
  resolution: 0.25
  size_m: [60.0, 8.0]
  obstacles:
    - [40.0, 0.0, 50.0, 3.125]
    - [40.0, 4.875, 50.0, 8.0]
stations:
  - {name: W, kind: paper_roll_store, pose: [3.0, 4.0, 0.0], service_s: 3}
  - {name: E, kind: press_feed, pose: [57.0, 4.0, 0.0], service_s: 3}
fleet:
  max_speed_mps: 1.5
  payload_kg: 1000
  agvs:
    - {id: a, start: [2.0, 4.0, 0.0]}
zones:
  - {name: lane, kind: same_direction, rect: [40.0, 3.125, 50.0, 4.875]}
