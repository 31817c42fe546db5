"""The reference pages of the docs (docs/reference/*.md) are what their generators print
now, so they cannot drift from the code and files they are generated from; and the
tables those generators read are the ones the code uses."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import REPO
from tireforce import cli, diagnosis
from tireforce.cli import main
from tireforce.estimator import outputs
from tireforce.reference_pages import PAGES, attribute_docs
from tireforce.replay import CSV_COLUMN_DOCS, CSV_COLUMNS, CSV_HEADER

REFERENCE = REPO / "docs" / "reference"


@pytest.mark.parametrize("name", sorted(PAGES))
def test_the_committed_page_is_the_generated_one(name: str) -> None:
    page = REFERENCE / f"{name}.md"
    assert page.read_text() == PAGES[name](), (
        f"{page.relative_to(REPO)} is stale: tireforce reference all --out docs/reference")


def test_every_page_is_generated_and_in_the_nav() -> None:
    assert {p.stem for p in REFERENCE.glob("*.md")} == set(PAGES)
    nav = (REPO / "mkdocs.yml").read_text()
    assert all(f"reference/{name}.md" in nav for name in PAGES)


def test_the_cli_names_every_page_and_writes_them(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert tuple(PAGES) == cli.REFERENCE_PAGES
    assert main(["reference", "bits"]) == 0
    assert capsys.readouterr().out == PAGES["bits"]()
    assert main(["reference", "all", "--out", str(tmp_path)]) == 0
    for name, generate in PAGES.items():
        assert (tmp_path / f"{name}.md").read_text() == generate()
    assert main(["reference", "all"]) == 2
    assert "needs --out" in capsys.readouterr().err


def test_every_bit_has_its_docstring_in_the_page() -> None:
    docs = attribute_docs(outputs)
    text = PAGES["bits"]()
    for name in vars(outputs):
        if name.startswith(("VALID_", "FLAG_", "HEALTH_", "ADAPT_", "MODE_")) \
                and isinstance(getattr(outputs, name), int) and name != "VALID_ALL":
            assert name in docs, f"{name}: no docstring (the reference is made from it)"
            assert f"`{name}`" in text or name.startswith("MODE_")


def test_the_csv_page_is_the_csv_header() -> None:
    assert tuple(name for name, _ in CSV_COLUMN_DOCS) == CSV_COLUMNS
    assert ",".join(CSV_COLUMNS) + "\n" == CSV_HEADER
    text = PAGES["csv"]()
    assert all(f"| `{name}` |" in text for name in CSV_COLUMNS)


def test_the_exit_codes_are_the_codes_the_commands_return() -> None:
    assert cli.EXIT_NOTHING_ESTIMATED == diagnosis.EXIT_NOTHING_ESTIMATED
    for command, codes in cli.EXIT_CODES.items():
        assert command == "" or command in cli.COMMANDS
        assert [c for c, _ in codes] == sorted({c for c, _ in codes})


def test_every_option_of_every_command_is_in_the_cli_page() -> None:
    text = PAGES["cli"]()
    parser = cli._parser(None)
    for action in parser._subparsers._group_actions[0].choices.values():  # type: ignore[union-attr]
        for option in action._actions:
            for string in option.option_strings:
                if string not in ("-h", "--help"):
                    assert f"`{string}" in text, string
