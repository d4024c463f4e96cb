"""What the distributed runtime's nodes share: the sim wire, the site clock, tokens, signals.

- :mod:`~fleet.runtime.simwire`: world <-> agents <-> dispatcher messages of a simulated
  site and their keys under ``fleet/{site}/sim/**``;
- :mod:`~fleet.runtime.clock`: site time from the wall clock or the world's;
- :mod:`~fleet.runtime.tokens`: liveliness tokens with change callbacks, the router link;
- :mod:`~fleet.runtime.process`: a node's signals, stop event and waits.

Their subscribers, queryables and queries are :mod:`fleet.transport`'s JSON wrappers
(:func:`~fleet.transport.subscribe_json`, :func:`~fleet.transport.serve_bytes`,
:func:`~fleet.transport.query_json`).
"""

from __future__ import annotations

__all__: list[str] = []
