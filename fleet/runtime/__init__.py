"""What the distributed runtime's nodes share: the sim wire, the site clock, tokens, the API.

- :mod:`~fleet.runtime.simwire`: world <-> agents <-> dispatcher messages of a simulated
  site and their keys under ``fleet/{site}/sim/**``;
- :mod:`~fleet.runtime.clock`: site time from the wall clock or the world's;
- :mod:`~fleet.runtime.tokens`: liveliness tokens with change callbacks, the router link;
- :mod:`~fleet.runtime.api`, :mod:`~fleet.runtime.inbox`: the names the nodes use for
  :mod:`fleet.transport`'s queryables, queries and subscribers of protocol messages;
- :mod:`~fleet.runtime.process`: a node's signals, stop event and waits.
"""

from __future__ import annotations

__all__: list[str] = []
