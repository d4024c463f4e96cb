"""Options and checks that several sub-commands share: the site, the zenoh connection,
the fleet size, where a campaign's shifts run."""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

import yaml

from agvfleet.cli import UserError
from fleet.site import Site
from fleet.transport import DEFAULT_ENDPOINT

__all__ = ["DEFAULT_FLEET_MAX", "ShiftPool", "add_connection_arguments", "add_pool_arguments",
           "agvs_argument", "check_agvs", "check_pool_arguments", "fleet_size",
           "removed_option", "shift_pool", "site_argument", "site_name"]

# --agvs not given: the site's AGVs, but no more than this many.
DEFAULT_FLEET_MAX = 8


def site_argument(parser: argparse.ArgumentParser) -> None:
    """The positional SITE (a site file or a bundled site's name)."""
    parser.add_argument("site", nargs="?", default=os.environ.get("AGVFLEET_SITE",
                                                                  "printing-factory"),
                        help="a site file or a bundled site name (default: $AGVFLEET_SITE "
                             "or printing-factory)")


def site_name(site: str) -> str:
    """The name of the site a site file describes (its ``name:``), or ``site`` itself when it
    is a name (of a site running anywhere, bundled or not); UserError for a file that is
    missing or names no site."""
    path = Path(site)
    if path.is_file():
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise UserError(f"{site}: cannot read the site file: "
                            f"{str(exc).splitlines()[0]}") from None
        name = data.get("name") if isinstance(data, dict) else None
        if not isinstance(name, str) or not name:
            raise UserError(f"{site}: the site file has no name: (the site's name)")
        return name
    if "/" in site or path.suffix.lower() in (".yaml", ".yml"):
        raise UserError(f"{site}: no such site file")
    return site


def add_connection_arguments(parser: argparse.ArgumentParser) -> None:
    """--connect, --config, --allow-remote and --log-level, as every node has them."""
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"the router's endpoint (repeatable; default {DEFAULT_ENDPOINT})")
    parser.add_argument("--config", metavar="FILE",
                        help="zenoh json5 client configuration (deploy/*.json5)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="accept endpoints that are not loopback (a real site's network)")
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")


def agvs_argument(parser: argparse.ArgumentParser) -> None:
    """--agvs N: the site's first N AGVs; not given, all the site has up to
    :data:`DEFAULT_FLEET_MAX` (see :func:`fleet_size`)."""
    parser.add_argument("--agvs", type=int, default=None, metavar="N",
                        help="the fleet is the site's first N AGVs (default: all the site "
                             f"has, up to {DEFAULT_FLEET_MAX})")


def fleet_size(agvs: int | None, site: Site) -> int:
    """The fleet size ``--agvs`` asks for (checked), or the default for the site."""
    check_agvs(agvs, site)
    return agvs if agvs is not None else min(len(site.agvs), DEFAULT_FLEET_MAX)


def removed_option(parser: argparse.ArgumentParser, option: str, instead: str) -> None:
    """A hidden ``option`` that is no more: using it is a one-line error naming ``instead``."""

    class _Removed(argparse.Action):
        def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                     values: object, option_string: str | None = None) -> None:
            parser.error(f"{option} is gone: write {instead}")

    parser.add_argument(option, action=_Removed, help=argparse.SUPPRESS)


def check_agvs(agvs: int | None, site: Site) -> None:
    """Refuse an ``--agvs`` outside 1..(the site's AGV count); None (not given) passes."""
    if agvs is not None and not 1 <= agvs <= len(site.agvs):
        raise UserError(f"--agvs must be 1..{len(site.agvs)} for site {site.name!r}, "
                        f"got {agvs}")


class ShiftPool:
    """Where a campaign's shifts run: a local process pool or a Dask distributed cluster.

    ``executor`` is a :class:`concurrent.futures.Executor` either way; ``slots`` is how many
    shifts it runs at once; ``where`` says which, for the progress line.
    """

    def __init__(self, executor: Executor, slots: int, where: str,
                 close: Callable[[], None]) -> None:
        self.executor = executor
        self.slots = slots
        self.where = where
        self._close = close

    def __enter__(self) -> ShiftPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self._close()


def add_pool_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers (a local process pool) and --cluster (a Dask distributed scheduler)."""
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="shifts run at once in local processes (default: the number of "
                             "cores, here %(default)s)")
    parser.add_argument("--cluster", metavar="ADDRESS", default=None,
                        help="run the shifts on a running Dask distributed cluster instead, "
                             "e.g. tcp://127.0.0.1:8786 (its workers must import this "
                             "agvfleet and read the site file at the same path)")


def check_pool_arguments(args: argparse.Namespace) -> None:
    """Refuse a bad --workers or --cluster before anything runs."""
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if args.cluster is not None and not _CLUSTER_ADDRESS.fullmatch(args.cluster):
        raise UserError(f"--cluster {args.cluster!r} is not a scheduler address such as "
                        "tcp://127.0.0.1:8786")


_CLUSTER_ADDRESS = re.compile(r"(tcp|tls)://[^\s/:]+:\d{1,5}")


def shift_pool(args: argparse.Namespace, timeout_s: float = 10.0,
               initializer: Callable[[], None] | None = None) -> ShiftPool:
    """The pool ``--workers``/``--cluster`` ask for (use it in a ``with``); a cluster that
    does not answer within ``timeout_s`` seconds, or has no worker, is a UserError.
    ``initializer`` runs at the start of each local worker process. Closing the pool ends
    what still runs on it (a shift abandoned on Ctrl-C), locally by ending its workers."""
    if args.cluster is None:
        pool = ProcessPoolExecutor(max_workers=args.workers, initializer=initializer)

        def close() -> None:
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=True, cancel_futures=True)

        return ShiftPool(pool, args.workers, f"{args.workers} local workers", close)
    try:
        from distributed import Client  # only a clustered run pays for importing Dask
    except ImportError:
        raise UserError("--cluster needs Dask distributed: pip install 'agvfleet[cluster]'") \
            from None

    try:
        client = Client(args.cluster, timeout=timeout_s,  # type: ignore[no-untyped-call]
                        set_as_default=False)
    except OSError as exc:
        raise UserError(f"--cluster {args.cluster}: no Dask scheduler answered within "
                        f"{timeout_s:g} s ({type(exc).__name__})") from None
    threads = sum(client.nthreads().values())  # type: ignore[no-untyped-call]
    if threads == 0:
        client.close()  # type: ignore[no-untyped-call]
        raise UserError(f"--cluster {args.cluster}: the scheduler has no worker")
    # pure=False: every submission is run, never taken for another one's cached result
    executor = client.get_executor(pure=False)  # type: ignore[no-untyped-call]
    return ShiftPool(executor, threads, f"the Dask cluster at {args.cluster} ({threads} "
                     "threads)", client.close)
