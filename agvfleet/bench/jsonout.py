"""The ``--json FILE`` option every benchmark shares: its figures as one JSON object.

The object holds what the benchmark printed, under the benchmark's own keys, and three
keys of its own:

* ``benchmark``: the registered name (``planner``, ``dwa``, ...);
* ``command``: the command line that reproduces the run (``agvfleet bench NAME`` and every
  option that differs from its default; ``--json`` itself left out);
* ``machine``: what it ran on (CPU model, cores, Python, numpy, numba, operating system).

``python -m agvfleet.devtools.benchmarks_md`` turns a folder of such files into
``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agvfleet.bench import load

__all__ = ["add_json_argument", "command_line", "machine", "typed_command", "write_json"]

_SKIP = {"help", "json"}


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--json FILE`` to a benchmark's options."""
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the figures to FILE as one JSON object")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _version(module: str) -> str | None:
    try:
        return str(importlib.import_module(module).__version__)
    except ImportError:
        return None


def machine() -> dict[str, Any]:
    """The machine and software a benchmark runs on."""
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "system": f"{platform.system()} {platform.release()}",
    }


def _word(value: Any) -> str:
    """A value as typed on a command line: a whole float without its ``.0``."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _render(action: argparse.Action, value: Any) -> list[str]:
    """The words that set ``action`` to ``value`` on a command line."""
    if isinstance(action, argparse._StoreTrueAction):
        return [action.option_strings[0]] if value else []
    values = value if isinstance(value, list | tuple) else [value]
    words = [_word(v) for v in values]
    return words if not action.option_strings else [action.option_strings[0], *words]


def typed_command(argv: Sequence[str], without: str = "--json",
                  flags: Sequence[str] = ()) -> str:
    """``agvfleet`` and the words of ``argv`` as they were typed, less the option
    ``without`` and its value (``--json FILE`` or ``--json=FILE``) and the ``flags``."""
    words = ["agvfleet"]
    skip_value = False
    for word in argv:
        if skip_value:
            skip_value = False
        elif word == without:
            skip_value = True
        elif not word.startswith(without + "=") and word not in flags:
            words.append(word)
    return " ".join(shlex.quote(w) for w in words)


def _default(action: argparse.Action) -> Any:
    """The option's default as the parsed value (argparse converts a string default with
    the option's type)."""
    if isinstance(action.default, str) and callable(action.type):
        return action.type(action.default)
    return action.default


def command_line(name: str, args: argparse.Namespace) -> str:
    """The command line that reproduces the run: the words typed (``args.argv``, set by
    :func:`agvfleet.cli.main`) where there are any, else ``agvfleet bench NAME`` with every
    option of ``args`` that differs from its default."""
    argv = getattr(args, "argv", None)
    if argv:
        return typed_command(argv)
    parser = argparse.ArgumentParser(add_help=False)
    load(name).add_arguments(parser)
    words = ["agvfleet", "bench", name]
    for action in parser._actions:
        if action.dest in _SKIP or not hasattr(args, action.dest):
            continue
        value = getattr(args, action.dest)
        if value == _default(action):
            continue
        words.extend(_render(action, value))
    return " ".join(shlex.quote(w) for w in words)


def _clean(value: Any) -> Any:
    """``value`` with non-finite floats as None (JSON has no NaN or infinity)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def write_json(path: Path, name: str, args: argparse.Namespace,
               figures: dict[str, Any], command: str | None = None) -> dict[str, Any]:
    """Write ``figures`` with the benchmark's name, command line (``command``, else
    :func:`command_line`'s) and machine to ``path``; returns the object written."""
    record: dict[str, Any] = _clean({
        "benchmark": name, "command": command if command is not None else
        command_line(name, args), "machine": machine(), **figures})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return record
