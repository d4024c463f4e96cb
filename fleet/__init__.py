"""The fleet's shared layer and the dispatcher.

Shared by agents, the dispatcher and the simulator: the VDA 5050 and job-API messages
(:mod:`fleet.protocol`), the zenoh transport (:mod:`fleet.transport`) and process runtime
(:mod:`fleet.runtime`), the site model (:mod:`fleet.site`), the job model
(:mod:`fleet.jobs`), the traffic rules both sides compute (:mod:`fleet.traffic_rules`) and
plain telemetry frames (:mod:`fleet.telemetry`). On top of them, and imported by neither
agents nor each other: the dispatcher (:mod:`fleet.dispatch`) and the Rerun side of
telemetry (:mod:`fleet.viewer`).
"""
