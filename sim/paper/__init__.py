"""The experiments of Sang et al. (2024), reproduced without the fleet simulator.

``maps`` builds the paper-style grids, ``world`` steps one AGV among unknown and
moving obstacles and counts collisions, ``controllers`` are the three ways of
driving the paper compares, ``experiments`` runs the tables and the random
study; the report is written by :mod:`agvfleet.reports.paper`.
"""

__all__: list[str] = []
