"""Sub-commands of the ``agvfleet`` command line, one module each.

Each module defines ``register(subparsers)`` which adds its parser and sets
``func`` to a callable ``(args) -> int`` (the exit status).
"""
