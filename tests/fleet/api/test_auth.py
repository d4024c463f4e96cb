"""Token files: roles, holders, and every bad line refused with its file and line."""

from __future__ import annotations

from pathlib import Path

import pytest

from fleet.api.auth import Role, TokenFileError, load_tokens, parse_tokens

ROOT = Path(__file__).resolve().parents[3]
GOOD = "# comment\n\nmes:operator:mes-token-0123456789abcdef\nboard:viewer:board-token-0123456789\n"


def test_holders_and_roles() -> None:
    tokens = parse_tokens(GOOD)
    mes = tokens.holder("Bearer mes-token-0123456789abcdef")
    assert mes is not None and mes.name == "mes" and mes.role is Role.OPERATOR
    assert mes.may(Role.VIEWER) and mes.may(Role.OPERATOR) and not mes.may(Role.ADMIN)
    board = tokens.holder("bearer  board-token-0123456789 ")
    assert board is not None and not board.may(Role.OPERATOR)
    for header in (None, "", "Bearer", "Bearer ", "Basic mes-token-0123456789abcdef",
                   "Bearer mes-token-0123456789abcde", "mes-token-0123456789abcdef"):
        assert tokens.holder(header) is None, header


def test_the_example_file_loads() -> None:
    tokens = load_tokens(ROOT / "deploy" / "api-tokens.example.txt")
    assert len(tokens) == 4


@pytest.mark.parametrize(("text", "message"), [
    ("mes:operator\n", "<tokens>:1: expected name:role:token"),
    ("mes:boss:mes-token-0123456789abcdef\n", "role 'boss' is not viewer, operator or admin"),
    ("mes:viewer:short\n", "at least 16 printable characters"),
    ("mes:viewer:has space in it 0123456789\n", "at least 16 printable characters"),
    ("m e s:viewer:mes-token-0123456789abcdef\n", "name 'm e s' must be"),
    (GOOD + "other:viewer:mes-token-0123456789abcdef\n", ":5: the token of 'other' is "
     "already 'mes''s"),
    (GOOD + "mes:viewer:another-token-0123456789\n", ":5: 'mes' has a token already"),
    ("# nothing\n", "no tokens"),
])
def test_bad_lines_are_refused(text: str, message: str) -> None:
    with pytest.raises(TokenFileError) as info:
        parse_tokens(text)
    assert message in str(info.value)
    assert len(str(info.value).splitlines()) == 1


def test_an_unreadable_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(TokenFileError, match="cannot read token file"):
        load_tokens(tmp_path / "missing.txt")
    (tmp_path / "bad.txt").write_bytes(b"\xff\xfe")
    with pytest.raises(TokenFileError, match="cannot read token file"):
        load_tokens(tmp_path / "bad.txt")
