"""Regenerate the documentation's validation results (``make validation-docs``).

Runs :data:`COMMAND` (``tireforce validate``: every scenario, both methods, the realistic
noise preset on a seed the tuning was not fitted on) into a temporary directory and writes
its ``report.md``, under a header with the date, the commit and the command, and its nominal
plots to ``docs/explanation/validation-results/``. A few minutes on 2 cores.

    .venv/bin/python benchmarks/validation_docs.py [--jobs N]
"""

from __future__ import annotations

import argparse
import datetime
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "explanation" / "validation-results"
COMMAND = ["tireforce", "validate", "--config", "config/tireforce.yaml", "--noise", "realistic",
           "--seed", "5", "--method", "rls", "--method", "kalman"]
"""The validation the page shows (``--out`` and ``--jobs`` added)."""


GIT = shutil.which("git") or "/usr/bin/git"


def commit() -> str:
    """The checkout's commit, with ``+changes`` when the work tree differs from it."""
    head = subprocess.run([GIT, "rev-parse", "--short=12", "HEAD"], cwd=REPO, check=True,  # noqa: S603
                          capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run([GIT, "status", "--porcelain", "--untracked-files=no",  # noqa: S603
                            "src",
                            "config", "dbc"], cwd=REPO, check=True, capture_output=True,
                           text=True).stdout.strip()
    return head + ("+changes" if dirty else "")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    exe = Path(sys.executable).parent / "tireforce"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(exe), *COMMAND[1:], "--jobs", str(args.jobs), "--out", tmp]
        subprocess.run(cmd, cwd=REPO, check=True)  # noqa: S603 (this checkout's tireforce)
        report = (Path(tmp) / "report.md").read_text()
        if OUT.exists():
            shutil.rmtree(OUT)
        OUT.mkdir(parents=True)
        for png in Path(tmp).glob("*.png"):
            if png.name in report:
                shutil.copy(png, OUT / png.name)
    shown = " ".join(COMMAND) + " --jobs 2 --out DIR"
    body = report.split("\n", 1)[1] if report.startswith("# ") else report
    header = (f"# Validation results\n\n"
              f"Generated on {datetime.date.today().isoformat()} at commit `{commit()}` by "
              f"`make validation-docs` (`benchmarks/validation_docs.py`), which runs\n\n"
              f"```\n{shown}\n```\n\nand keeps its `report.md` and plots as they are: do not "
              "edit, regenerate. What the columns mean and how the matrix is built: "
              "[Validation](../validation.md).\n")
    (OUT / "report.md").write_text(header + body)
    print(OUT / "report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
