"""Counting the raw SocketCAN loop's allocator calls in a window of steps, shared by the
host test over a socket pair (``tests/test_raw_loop_alloc.py``) and the SocketCAN tier on
vcan0 (``tests/test_socketcan.py``).

:func:`build_hook` compiles ``tests/tools/alloccount.c`` (the project's shared tool: its
``counts()`` is the assertion's) or ``tests/tools/allocwhere.c`` (the same hook, which also
records each step's count and where each call came from, without an object while it
records: the diagnosis). :class:`Window` is the ``on_step`` callback: at step ``first`` it
reads the counter twice back to back, at step ``last`` twice again and stops the daemon.
The loop's calls are the window's less one reading's own (the two readings at each end
measure it; the test also checks that both ends' readings cost the same).
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from conftest import REPO

TOOLS = REPO / "tests" / "tools"


def build_hook(name: str, out_dir: Path) -> ModuleType:
    """``tests/tools/<name>.c`` built with alloccount.c's build line, loaded (not installed)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc, gcc) to build the allocator hook")
    so = out_dir / (name + str(sysconfig.get_config_var("EXT_SUFFIX")))
    subprocess.run([cc, "-shared", "-fPIC", "-O2", f"-I{sysconfig.get_paths()['include']}",
                    f"-I{np.get_include()}", str(TOOLS / f"{name}.c"), "-o", str(so)],
                   check=True, capture_output=True, timeout=300)
    spec = importlib.util.spec_from_file_location(name, so)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _calls(before: tuple[int, ...], after: tuple[int, ...]) -> int:
    return sum(b - a for a, b in zip(before[:3], after[:3], strict=True))


def _refill_tuples() -> None:
    """Tuples of the readings' length (5) made and dropped, into CPython's free list: the
    readings' own tuples, kept until the end, then do not take the ones the loop's calls
    reuse (a ctypes call's argument tuple), which would be allocated once in the window."""
    junk = [(k, k, k, k, k) for k in range(16)]
    del junk


class Window:
    """``daemon.on_step = Window(daemon, hook, first, last)``; after ``daemon.run()``:
    :attr:`calls` (the loop's, readings' own subtracted), :attr:`readings` (each end's
    pair), :attr:`frames` (received in the window). With ``where`` (allocwhere's module,
    installed) each step of the window is also marked with the frames received so far."""

    def __init__(self, daemon: Any, hook: ModuleType, first: int, last: int,
                 where: ModuleType | None = None) -> None:
        self.daemon = daemon
        self.counts = hook.counts
        self.first = float(first)
        self.last = float(last)
        self.where = where
        self.marks: list[Any] = [None, None, None, None]
        self.received = [0.0, 0.0]
        self.step = [0.0]
        self.blocks = [0, 0]
        """sys.getallocatedblocks() just outside the window's two ends."""

    def __call__(self, out: Any) -> None:
        n = self.step[0] + 1.0
        self.step[0] = n
        where = self.where
        if where is not None and self.first < n <= self.last:
            where.mark(self.daemon.raw_reader.received)
        if n == self.first:
            _refill_tuples()
            self.blocks[0] = sys.getallocatedblocks()
            if where is not None:  # the readings' own calls recorded too
                where.start(int(self.last - self.first) + 2)
            self.received[0] = self.daemon.raw_reader.received
            marks = self.marks
            marks[0] = self.counts()
            marks[1] = self.counts()
        elif n == self.last:
            marks = self.marks
            marks[2] = self.counts()
            marks[3] = self.counts()
            if where is not None:
                where.stop()
            self.blocks[1] = sys.getallocatedblocks()
            self.received[1] = self.daemon.raw_reader.received
            self.daemon.request_stop("counted")

    @property
    def done(self) -> bool:
        return self.marks[3] is not None

    @property
    def readings(self) -> tuple[int, int]:
        m = self.marks
        return _calls(m[0], m[1]), _calls(m[2], m[3])

    @property
    def calls(self) -> int:
        m = self.marks
        return _calls(m[1], m[2]) - _calls(m[0], m[1])

    @property
    def frames(self) -> float:
        return self.received[1] - self.received[0]

    def report(self) -> str:
        """The window's steps that made calls and each call's origin (allocwhere's)."""
        where = self.where
        if where is None:
            return ""
        steps = where.steps()
        calls = where.calls()
        lines = [f"{len(steps)} steps marked, {len(calls)} calls recorded "
                 f"({where.lost()} not recorded); blocks allocated {self.blocks[0]} -> "
                 f"{self.blocks[1]}"]
        free = [s[3] for s in steps]
        if free:
            lines.append(f"float free list at the steps' ends: min {min(free)} max {max(free)}"
                         f"; blocks in use {steps[0][4]} -> {steps[-1][4]}")
        prev_calls, prev_ns, prev_x, _, prev_b = steps[0] if steps else (0, 0, 0.0, 0, 0)
        for k, (c, ns, x, f, b) in enumerate(steps[1:], start=1):
            if c != prev_calls or b != prev_b:
                lines.append(f"step {self.first + k + 1:.0f}: {c - prev_calls} calls, "
                             f"{b - prev_b:+d} blocks, {(ns - prev_ns) / 1e6:.2f} ms since the "
                             f"last, {x - prev_x:.0f} frames, float free list {f} at its end")
            prev_calls, prev_ns, prev_x, prev_b = c, ns, x, b
        for mark, dom, size, main, py, cframes, floats_free, _ in calls:
            lines.append(f"  step {self.first + mark + 1:.0f} dom {dom} size {size} main {main} "
                         f"float free list {floats_free}: "
                         + " <- ".join(f"{Path(f).name}:{fn}:{ln}" for f, fn, ln in py)
                         + " | " + " <- ".join(cframes[2:8]))
        return "\n".join(lines)
