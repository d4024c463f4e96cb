# The AGVs the dispatcher serves over MQTT (agvfleet dispatcher SITE --mqtt URL --registry FILE).
# Each serial must be an AGV of the site (its size, speeds and start come from there).
# The protocol version (2.0.x, 2.1.x) is read from each AGV's connection and factsheet.
agvs:
  - serial: agv-05
    manufacturer: acme          # third level of its topics: uagv/v2/acme/agv-05/...
    user: acme-agv-05           # its broker login (default: the serial number)
  - serial: agv-06
    manufacturer: robotico
    interface: uagv             # first level (default uagv)
