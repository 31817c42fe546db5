"""Every shell command the tutorials (and the README) show runs here, on the shipped files,
and prints what the page shows.

A page's commands are its ```` ```console ```` blocks: ``$ COMMAND`` (continued over lines
ending in ``\\``), then the output it prints (stdout and stderr, as a terminal shows them).
In the output, a line ``...`` stands for any lines and ``...`` within a line for any text
(times, throughputs, absolute paths). The commands of a page run in order in one shell
environment per command, in the repository, with ``$OUT`` a fresh temporary directory of
the page (every output goes there, never over an input) and this virtual environment's
``bin`` first on ``PATH``; each must exit 0. A page that writes to ``$OUT`` first shows the
reader ``OUT=$(mktemp -d)`` (the set-up the test makes itself: as a command, not run).
A shell block that is not a ``console`` block must say why it is not run, in an HTML
comment ``<!-- not run: REASON -->`` just before it (root, systemd, a CAN interface, a long
run).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

PAGES = [*sorted((REPO / "docs" / "tutorials").glob("*.md")), REPO / "README.md"]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
SHELLS = {"console", "sh", "bash", "shell"}
BASH = shutil.which("bash") or "/bin/bash"
MAKE_OUT = "OUT=$(mktemp -d)"
"""The reader's own output directory; the test gives each page a fresh one instead."""


def commands(text: str) -> list[tuple[str, str]]:
    """(command, expected output) of every ``console`` block, in order."""
    found: list[tuple[str, str]] = []
    for lang, body in FENCE.findall(text):
        if lang != "console":
            continue
        lines = body.splitlines()
        i = 0
        while i < len(lines):
            if not lines[i].startswith("$ "):
                raise AssertionError(f"console block: output before a command: {lines[i]!r}")
            cmd = [lines[i][2:]]
            while cmd[-1].endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd.append(lines[i])
            i += 1
            out = []
            while i < len(lines) and not lines[i].startswith("$ "):
                out.append(lines[i])
                i += 1
            found.append(("\n".join(cmd), "\n".join(out)))
    return found


def pattern(expected: str) -> re.Pattern[str]:
    """``expected`` as a regular expression: a line ``...`` any lines, ``...`` in a line
    any text; trailing spaces ignored."""
    parts = []
    for line in expected.splitlines():
        if line.strip() == "...":
            parts.append(r"(?:[^\n]*\n)*?")
        else:
            parts.append(".*?".join(map(re.escape, line.rstrip().split("..."))) + r"\n")
    return re.compile("".join(parts), re.S)


def normalised(output: str) -> str:
    return "".join(line.rstrip() + "\n" for line in output.splitlines())


def test_the_pattern_of_an_ellipsis() -> None:
    assert pattern("a ... b\n...\nend").fullmatch("a 1.5 s b\nx\ny\nend\n")
    assert pattern("a\n...\nend").fullmatch("a\nend\n")
    assert not pattern("a 1 b").fullmatch("a 2 b\n")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_shell_block_is_run_or_says_why_not(page: Path) -> None:
    text = page.read_text()
    for match in FENCE.finditer(text):
        if match.group(1) in SHELLS - {"console"}:
            before = text[:match.start()].rstrip().splitlines()[-1:]
            assert before and re.fullmatch(r"<!-- not run: .+ -->", before[0]), (
                f"{page.name}: a {match.group(1)} block that is not checked: make it a "
                f"console block with its output, or say why above it:\n{match.group(0)}")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_the_commands_print_what_the_page_shows(page: Path, tmp_path: Path) -> None:
    env = dict(os.environ, OUT=str(tmp_path), COLUMNS="100",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("TIREFORCE_LOG_LEVEL", None)
    text = page.read_text()
    steps = commands(text)
    first_use = next((cmd for cmd, _ in steps if "$OUT" in cmd), None)
    made = text.find(MAKE_OUT)
    assert first_use is None or 0 <= made < text.index(first_use), (
        f"{page.name}: a command writes to $OUT before the page shows `{MAKE_OUT}`")
    for cmd, expected in steps:
        if cmd == MAKE_OUT:
            assert not expected, f"{page.name}: `{MAKE_OUT}` prints nothing"
            continue
        proc = subprocess.run([BASH, "-c", f"set -eo pipefail\n{cmd}"], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              timeout=120, check=False)
        got = normalised(proc.stdout)
        assert proc.returncode == 0, f"{page.name}: $ {cmd}\nexit {proc.returncode}\n{got}"
        assert pattern(expected).fullmatch(got), (
            f"{page.name}: $ {cmd}\nshows:\n{expected}\nprints:\n{got}")
