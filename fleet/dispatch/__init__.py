"""The dispatcher: jobs to AGVs (assignment, admission, the job store), travel
estimates, traffic coordination, and its zenoh services. Uses the shared layer of
:mod:`fleet` (protocol, transport, site, jobs, telemetry frames), never agents or sim.

:class:`fleet.dispatch.dispatcher.Dispatcher` is a facade over what it knows
(:mod:`fleet.dispatch.fleet_state`) and its policies, a module each: the dispatch round
(:mod:`fleet.dispatch.rounds`), the periodic chores (:mod:`fleet.dispatch.chores`),
following the agents' states (:mod:`fleet.dispatch.following`), the watchdog
(:mod:`fleet.dispatch.watchdog`) and the refuges (:mod:`fleet.dispatch.refuges`); the
orders they send go through :mod:`fleet.dispatch.sending`."""
