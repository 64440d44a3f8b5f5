"""The command line registers every subcommand, evaluate included (no optional import hides it)."""

from __future__ import annotations

import pytest

from app.cli import build_parser


def test_every_subcommand_is_registered():
    parser = build_parser()
    for argv in (["serve"], ["worker"], ["migrate"], ["prune"], ["demo"], ["evaluate", "--json"]):
        assert callable(parser.parse_args(argv).func), argv


def test_unknown_subcommand_is_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["fly"])
    assert exc.value.code == 2
