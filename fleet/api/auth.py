"""Bearer tokens with roles, from a file (``deploy/api-tokens.example.txt``).

One token a line, ``name:role:token``; blank lines and ``#`` comments are skipped.

- ``name``: who holds the token (a system such as ``mes``, or a person); recorded as
  ``by`` with every AGV command and in the API's log;
- ``role``: ``viewer`` (read everything), ``operator`` (a viewer that also submits and
  cancels jobs and commands AGVs) or ``admin`` (an operator that may also reload the
  token file);
- ``token``: at least 16 characters, no whitespace or ``:``; every token unique.

A bad line raises :class:`TokenFileError` naming the file and the line; nothing is
loaded then. Tokens are compared in constant time.

Example::

    tokens = load_tokens("/etc/agvfleet/api-tokens.txt")
    holder = tokens.holder("Bearer s3cret-token-0123456789")   # None if unknown
    holder.may(Role.OPERATOR)
"""

from __future__ import annotations

import hmac
import re
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

from fleet.errors import FleetError

__all__ = ["MIN_TOKEN_CHARS", "Role", "TokenFileError", "TokenHolder", "Tokens", "load_tokens",
           "parse_tokens"]

MIN_TOKEN_CHARS = 16
"""The shortest token a file may hold."""

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")
_TOKEN = re.compile(r"^[\x21-\x39\x3b-\x7e]+$")   # printable ASCII, no space, no ':'


class Role(IntEnum):
    """What a token may do; each role may do all that the ones below it may."""

    VIEWER = 1
    OPERATOR = 2
    ADMIN = 3

    @property
    def label(self) -> str:
        """The role's name as the token file and the API write it."""
        return self.name.lower()


class TokenFileError(FleetError, ValueError):
    """A token file that cannot be used: which file, which line, what is wrong."""


@dataclass(frozen=True)
class TokenHolder:
    """Who holds a token, and in which role."""

    name: str
    role: Role

    def may(self, role: Role) -> bool:
        """Whether this holder may do what ``role`` may."""
        return self.role >= role


class Tokens:
    """The tokens of one file (see the module docstring)."""

    def __init__(self, entries: dict[str, TokenHolder], source: str = "") -> None:
        self._entries = dict(entries)
        self.source = source

    def __len__(self) -> int:
        return len(self._entries)

    def holder(self, authorization: str | None) -> TokenHolder | None:
        """The holder of an ``Authorization: Bearer TOKEN`` header's token; None if the
        header is missing, not a bearer token, or the token is unknown."""
        if not authorization:
            return None
        scheme, _, token = authorization.strip().partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            return None
        given = token.strip().encode()
        found: TokenHolder | None = None
        for known, holder in self._entries.items():
            # every entry is compared, so the time taken does not tell which one matched
            if hmac.compare_digest(known.encode(), given):
                found = holder
        return found


def parse_tokens(text: str, *, source: str = "<tokens>") -> Tokens:
    """The tokens of a token file's text; TokenFileError on the first bad line."""
    entries: dict[str, TokenHolder] = {}
    names: set[str] = set()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{source}:{number}"
        parts = line.split(":")
        if len(parts) != 3:
            raise TokenFileError(f"{where}: expected name:role:token, got {len(parts)} "
                                 "field(s)")
        name, role_text, token = (p.strip() for p in parts)
        if not _NAME.match(name):
            raise TokenFileError(f"{where}: name {name!r} must be 1..64 letters, digits, "
                                 "'_', '.', '@' or '-'")
        try:
            role = Role[role_text.upper()]
        except KeyError:
            raise TokenFileError(f"{where}: role {role_text!r} is not viewer, operator or "
                                 "admin") from None
        if len(token) < MIN_TOKEN_CHARS or not _TOKEN.match(token):
            raise TokenFileError(f"{where}: the token of {name!r} must be at least "
                                 f"{MIN_TOKEN_CHARS} printable characters without spaces "
                                 "or ':'")
        if token in entries:
            raise TokenFileError(f"{where}: the token of {name!r} is already "
                                 f"{entries[token].name!r}'s")
        if name in names:
            raise TokenFileError(f"{where}: {name!r} has a token already (one per name)")
        names.add(name)
        entries[token] = TokenHolder(name, role)
    if not entries:
        raise TokenFileError(f"{source}: no tokens (one name:role:token a line)")
    return Tokens(entries, source)


def load_tokens(path: str | Path) -> Tokens:
    """The tokens of a file; TokenFileError if it cannot be read or has a bad line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TokenFileError(f"cannot read token file {path}: {exc}") from None
    return parse_tokens(text, source=str(path))
