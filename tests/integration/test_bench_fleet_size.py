"""The transport and API benchmarks measure the fleet they say they measure: every state the load
generator offers reaches a dispatcher (and the API) that knows all of its AGVs, over zenoh and MQTT.

More AGVs than the dispatcher's default fleet (8) are offered, so that a bench whose
dispatcher keeps the default drops the rest as unknown AGVs and fails here. The figures
themselves are the benchmark's, not this test's: only the counts are asserted.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agvfleet.cli import main

_AGVS = 12   # more than the dispatcher's default fleet of 8


@pytest.mark.parametrize("transport", ["zenoh", "mqtt"])
def test_bench_transport_feeds_a_dispatcher_that_knows_every_agv(transport: str,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    args = ["bench", "transport", "--agvs", str(_AGVS), "--rate", "2", "--duration", "3s",
            "--warmup-duration", "2s", "--jobs-every", "1s", "--json", str(out)]
    if transport == "mqtt":
        args.append("--mqtt")
    assert main(args) == 0
    record = json.loads(out.read_text())
    assert record["dropped"] == 0, record
    assert record["ingested_per_s"] > 0, record
    # the goal line is the 100 x 10 Hz one: 12 x 2 Hz does not claim it
    assert record["goals"]["cpu_goal_load"] is False


def test_bench_api_lists_every_agv_it_offers(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    assert main(["bench", "api", "--agvs", str(_AGVS), "--rate", "2", "--gets", "5",
                 "--jobs", "3", "--sse-clients", "2", "--window", "1", "--warmup", "1",
                 "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["agvs_listed"] == _AGVS, record
    assert record["submit_order_n"] == record["submitted"] == 3, record
    assert record["sse_connected"] == 2, record
    for window in ("cpu_alone_percent", "cpu_with_sse_percent"):
        assert set(record[window]) == {"api", "bench", "dispatcher"}, record
        assert all(cpu > 0 for cpu in record[window].values()), record
