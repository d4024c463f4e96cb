"""``campaign`` and ``size`` on a Dask distributed cluster: a real ``dask scheduler`` and two
``dask worker`` processes on loopback, started and stopped here, give the records the local
process pool gives (wall-clock figures aside)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from distributed import Client

from agvfleet.cli import main

REPO = Path(__file__).resolve().parents[2]
DASK = Path(sys.executable).with_name("dask")
_WALL = ("wall_seconds", "real_time_factor")


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler and two single-thread workers on 127.0.0.1; the scheduler's address."""
    folder = tmp_path_factory.mktemp("dask")
    env = {**os.environ, "PYTHONPATH": str(REPO)}     # the workers import this checkout
    info = folder / "scheduler.json"
    logs = ExitStack()
    procs = [subprocess.Popen(
        [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(info)], env=env, cwd=folder,
        stdout=subprocess.DEVNULL, stderr=logs.enter_context((folder / "scheduler.log").open(
            "wb")))]
    try:
        for _ in range(600):                            # at most 60 s to come up
            if info.is_file() and info.stat().st_size > 0:
                break
            assert procs[0].poll() is None, (folder / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(info.read_text(encoding="utf-8"))["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen(
                [str(DASK), "worker", address, "--name", name, "--nthreads", "1",
                 "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                 "--local-directory", str(folder / name)], env=env, cwd=folder,
                stdout=subprocess.DEVNULL,
                stderr=logs.enter_context((folder / f"{name}.log").open("wb"))))
        with Client(address, timeout=30, set_as_default=False) as client:  # type: ignore[no-untyped-call]
            client.wait_for_workers(2, timeout=60)  # type: ignore[no-untyped-call]
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)
        logs.close()


def _records(text: str) -> list[dict[str, object]]:
    """The --json list printed after the table, wall-clock figures left out."""
    records = json.loads(text.strip().splitlines()[-1])
    for record in records:
        for key in _WALL:
            record["kpis"].pop(key)
    return sorted(records, key=lambda r: (r["spec"]["agvs"], r["spec"]["seed"]))


def _tasks_run(address: str) -> int:
    """How many shifts the scheduler has seen computed (a task prefix counts every task
    that ever reached a state: "memory" once per result)."""
    with Client(address, timeout=30, set_as_default=False) as client:  # type: ignore[no-untyped-call]
        return int(client.run_on_scheduler(  # type: ignore[no-untyped-call]
            lambda dask_scheduler: sum(
                prefix.state_counts.get("memory", 0)
                for name, prefix in dask_scheduler.task_prefixes.items()
                if name.startswith("run_shift"))))


@pytest.mark.timeout(600)
def test_a_campaign_on_the_cluster_gives_the_local_pools_records(
        cluster: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    common = ["campaign", "--sizes", "1,2", "--seeds", "1-2", "--duration", "36s", "--json"]
    before = _tasks_run(cluster)
    assert main([*common, "--cluster", cluster, "--out", str(tmp_path / "c")]) == 0
    remote, err = capsys.readouterr()
    assert f"on the Dask cluster at {cluster} (2 threads)" in err
    assert _tasks_run(cluster) - before == 4, "every shift ran on the cluster"
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "l")]) == 0
    local, _ = capsys.readouterr()
    assert _records(remote) == _records(local)
    assert len(_records(local)) == 4
    assert sorted(p.name for p in (tmp_path / "c").glob("*.json")) == \
        sorted(p.name for p in (tmp_path / "l").glob("*.json"))


@pytest.mark.timeout(600)
def test_a_size_search_on_the_cluster_takes_the_local_searchs_path(
        cluster: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    common = ["size", "--sizes", "1-2", "--seeds", "1", "--duration", "1m"]
    status = main([*common, "--cluster", cluster, "--out", str(tmp_path / "c")])
    remote, _ = capsys.readouterr()
    status_local = main([*common, "--workers", "1", "--out", str(tmp_path / "l")])
    local, _ = capsys.readouterr()
    assert status == status_local == 3          # a minute: no job done, no size carries
    assert remote.replace(str(tmp_path / "c"), "X") == local.replace(str(tmp_path / "l"), "X")
    for path in (tmp_path / "l").glob("*.json"):
        ours = json.loads(path.read_text(encoding="utf-8"))
        theirs = json.loads((tmp_path / "c" / path.name).read_text(encoding="utf-8"))
        for record in (ours, theirs):
            for key in _WALL:
                record["kpis"].pop(key)
        assert ours == theirs


def test_a_cluster_that_does_not_answer_is_one_line_and_runs_nothing(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with socket.socket() as s:                  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    status = main(["campaign", "--sizes", "1", "--seeds", "1", "--duration", "36s",
                   "--cluster", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert status == 1
    assert f"--cluster tcp://127.0.0.1:{port}: no Dask scheduler answered" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not list(tmp_path.glob("*.json"))
