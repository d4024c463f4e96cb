"""The dispatcher: jobs to AGVs (assignment, admission, the job store), travel
estimates, traffic coordination, and its zenoh services. Uses the shared layer of
:mod:`fleet` (protocol, transport, site, jobs, telemetry frames), never agents or sim."""
