"""Sub-commands of the ``agvfleet`` command line, one module each.

Each module defines ``register(subparsers)`` which adds its parser (or parsers) and sets
``func`` to a callable ``(args) -> int`` (the exit status); :data:`agvfleet.cli.COMMANDS`
names the module of each sub-command. What several commands share is in
:mod:`agvfleet.commands.options`.
"""
