#!/usr/bin/env python3
"""Set-up and everyday commands for agvfleet, needing nothing but Python 3.11+.

    python3 dev.py run      # the main job on the bundled defaults
    python3 dev.py test     # ruff, mypy, the layer contract and the test suite
    python3 dev.py bench planner|dwa|sim|fleet|transport
    python3 dev.py agvfleet ARGS...   # any agvfleet command inside the project's venv

Each command first makes ``.venv`` beside this file (once) and installs the
project into it in editable mode with the extras it needs; it reinstalls only
when ``pyproject.toml`` changes.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PYTHON = BIN / ("python.exe" if os.name == "nt" else "python")

# The main job: what README.md promises a new user sees first.
MAIN_JOB = ["up", "printing-factory", "--agvs", "8", "--duration", "600", "--seed", "1"]


def ensure_venv(extras: str) -> None:
    """Create .venv and install the project with ``extras`` unless already current."""
    if sys.version_info < (3, 11):  # noqa: UP036 - dev.py may be run by an older python3
        sys.exit(f"agvfleet needs Python 3.11 or newer, this is {sys.version.split()[0]}")
    if not PYTHON.exists():
        print(f"dev.py: creating {VENV}", file=sys.stderr)
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + extras.encode()).hexdigest()
    stamp = VENV / f".installed-{extras.replace(',', '-') or 'base'}"
    if stamp.exists() and stamp.read_text() == digest:
        return
    print(f"dev.py: installing agvfleet[{extras}] into {VENV}", file=sys.stderr)
    target = f"{ROOT}[{extras}]" if extras else str(ROOT)
    subprocess.run(
        [str(PYTHON), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
         "--editable", target],
        check=True,
    )
    stamp.write_text(digest)


# Programs from the system's packages that the tests drive for real: the MQTT broker of a
# site, and the headless browser (with its WebDriver) of the web console's tests.
SYSTEM_PACKAGES = {"mosquitto": "mosquitto", "chromium": "chromium",
                   "chromedriver": "chromium-driver"}


def ensure_system_packages() -> None:
    """Install the missing ones of SYSTEM_PACKAGES with apt-get where this is root on Debian.

    Elsewhere it only says which are missing: the MQTT tests then use a broker written in
    Python (amqtt), and the browser tests are skipped with that reason.
    """
    missing = [pkg for program, pkg in SYSTEM_PACKAGES.items() if shutil.which(program) is None]
    if not missing:
        return
    apt = shutil.which("apt-get")
    if apt is None or not hasattr(os, "geteuid") or os.geteuid() != 0:
        print(f"dev.py: not installing {' '.join(missing)} (needs root and apt-get); "
              "the tests that need them fall back or are skipped", file=sys.stderr)
        return
    print(f"dev.py: installing {' '.join(missing)} with apt-get", file=sys.stderr)
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run([apt, "update", "-qq"], check=False, env=env, stdout=subprocess.DEVNULL)
    done = subprocess.run([apt, "install", "-y", "-qq", "--no-install-recommends", *missing],
                          check=False, env=env, stdout=subprocess.DEVNULL)
    if done.returncode != 0:
        print(f"dev.py: apt-get could not install {' '.join(missing)}; the tests that need "
              "them fall back or are skipped", file=sys.stderr)


def run(args: list[str]) -> int:
    """Run a command inside the venv, from the project root, and return its exit status."""
    return subprocess.run(args, cwd=ROOT, check=False).returncode


def main(argv: list[str]) -> int:
    if not argv or argv[0] in {"-h", "--help", "help"}:
        print(__doc__)
        return 0
    command, rest = argv[0], argv[1:]
    if command == "run":
        ensure_venv("")
        return run([str(BIN / "agvfleet"), *MAIN_JOB, *rest])
    if command == "test":
        ensure_venv("dev")
        ensure_system_packages()
        for step in (
            [str(BIN / "ruff"), "check", "."],
            [str(BIN / "mypy")],
            [str(BIN / "lint-imports")],
            # worksteal: a worker that runs out of tests takes some of the other's long ones;
            # the 25 slowest are listed at the end, to see where the suite's time goes
            [str(PYTHON), "-m", "pytest", "-n", "2", "--dist", "worksteal", "--durations=25",
             *rest],
        ):
            status = run(step)
            if status != 0:
                return status
        return 0
    if command == "bench":
        ensure_venv("bench")
        return run([str(BIN / "agvfleet"), "bench", *rest])
    if command == "agvfleet":
        ensure_venv("dev,bench")
        return run([str(BIN / "agvfleet"), *rest])
    print(f"dev.py: unknown command {command!r}; try: run, test, bench, agvfleet", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
