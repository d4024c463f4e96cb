"""The AGV agent: controller core (order in, command and state out), vehicle seam, zenoh node.

The core, transport-free:

- :mod:`agents.controller`: :class:`AgentController`, one per AGV, with its instant
  actions (:mod:`agents.instant`) and reports (:mod:`agents.reporting`).
- :mod:`agents.observation`: what it is told each period (:class:`Observation`,
  :class:`Peers`, the protocols the simulator's objects fit).
- :mod:`agents.obstacles`: sensed points and other AGVs merged into one set of
  dynamic obstacles.
- :mod:`agents.known_map`: the static map prepared once per footprint, shared.
- :mod:`agents.actions`: node actions by blocking type; :mod:`agents.chargers`:
  where charging works; :mod:`agents.errors`: the named error and the VDA 5050
  errors the agent reports.

Around it: :mod:`agents.node` (the node: the world's vehicle and the peers on zenoh) and
its link to the master control, :mod:`agents.master_link` (zenoh) or
:mod:`agents.mqtt_link` (an MQTT broker), writing each message in the AGV's VDA 5050
version (:mod:`agents.wire_versions`).

Names are re-exported lazily (as in :mod:`planner`), so that importing one
module does not load the planner's compiled kernels.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agents.actions import ActionRunner
    from agents.chargers import ChargerCheck, ChargerSpots, no_chargers
    from agents.controller import (
        ORDER_ACTIONS,
        AgentController,
        ControllerConfig,
        InstantHandler,
        InstantOutcome,
    )
    from agents.errors import AgentErrorType, AgentInputError, agent_error, reject_order
    from agents.known_map import KnownMap
    from agents.observation import (
        AGV_KIND,
        Observation,
        ObservationLike,
        Peer,
        PeerLike,
        Peers,
        Sensed,
        SensedLike,
    )
    from agents.obstacles import MergeConfig, ObstacleMerger, merge_obstacles

_LAZY = {
    "ActionRunner": "agents.actions",
    "ChargerCheck": "agents.chargers",
    "ChargerSpots": "agents.chargers",
    "no_chargers": "agents.chargers",
    "ORDER_ACTIONS": "agents.controller",
    "AgentController": "agents.controller",
    "ControllerConfig": "agents.controller",
    "InstantHandler": "agents.controller",
    "InstantOutcome": "agents.controller",
    "AgentErrorType": "agents.errors",
    "AgentInputError": "agents.errors",
    "agent_error": "agents.errors",
    "reject_order": "agents.errors",
    "KnownMap": "agents.known_map",
    "AGV_KIND": "agents.observation",
    "Observation": "agents.observation",
    "ObservationLike": "agents.observation",
    "Peer": "agents.observation",
    "PeerLike": "agents.observation",
    "Peers": "agents.observation",
    "Sensed": "agents.observation",
    "SensedLike": "agents.observation",
    "MergeConfig": "agents.obstacles",
    "ObstacleMerger": "agents.obstacles",
    "merge_obstacles": "agents.obstacles",
}

__all__ = [
    "AGV_KIND",
    "ORDER_ACTIONS",
    "ActionRunner",
    "AgentController",
    "AgentErrorType",
    "AgentInputError",
    "ChargerCheck",
    "ChargerSpots",
    "ControllerConfig",
    "InstantHandler",
    "InstantOutcome",
    "KnownMap",
    "MergeConfig",
    "Observation",
    "ObservationLike",
    "ObstacleMerger",
    "Peer",
    "PeerLike",
    "Peers",
    "Sensed",
    "SensedLike",
    "agent_error",
    "merge_obstacles",
    "no_chargers",
    "reject_order",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
