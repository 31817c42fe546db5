"""Plots of force estimates against the truth (one PNG per run).

matplotlib is the optional ``report`` extra (``pip install -e '.[report]'``); it is imported
inside :func:`plot_methods` and drawn with the Agg backend through a ``Figure`` of its own
(no pyplot, no global backend switch).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tireforce.validation.metrics import FORCE_BITS, FORCE_SYMBOLS

FORCE_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Fx1, Fx2 (front wheels)", ("fx_fl", "fx_fr")),
    ("FyF, FyR (axles)", ("fy_front", "fy_rear")),
    ("FxR (rear axle)", ("fx_rear",)),
    ("Fz1..Fz4", ("fz_fl", "fz_fr", "fz_rl", "fz_rr")),
    ("Fy1, Fy2 (approximate)", ("fy_fl", "fy_fr")),
)
"""(subplot title, force columns) of each subplot, top to bottom."""

MATPLOTLIB_MISSING = ("the plots need matplotlib, the 'report' extra: "
                      "pip install -e '.[report]'")


class PlotsUnavailableError(RuntimeError):
    """matplotlib is not installed."""


def require_matplotlib() -> None:
    """Raise :class:`PlotsUnavailableError` (one line) when matplotlib cannot be imported."""
    try:
        import matplotlib  # noqa: F401, PLC0415 - the optional extra
    except ImportError:
        raise PlotsUnavailableError(MATPLOTLIB_MISSING) from None


def _invalid_spans(t_s: np.ndarray, invalid: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of each run of invalid steps, each widened by half a step."""
    if t_s.size == 0 or not invalid.any():
        return []
    half = 0.5 * float(np.median(np.diff(t_s))) if t_s.size > 1 else 0.0
    edges = np.diff(np.concatenate(([0], invalid.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(float(t_s[a]) - half, float(t_s[b]) + half) for a, b in zip(starts, ends, strict=True)]


@dataclass(frozen=True)
class Estimate:
    """One method's estimates over the steps ``t_s`` with their ``valid`` bit fields."""

    t_s: np.ndarray
    estimates: dict[str, np.ndarray]
    valid: np.ndarray


METHOD_STYLES: tuple[str | tuple[int, tuple[int, int]], ...] = ("-", "-.", ":", (0, (5, 1)))
"""Line style of each method's estimate, in the order given (the truth: dashed)."""


def plot_forces(path: Path, t_s: np.ndarray, estimates: dict[str, np.ndarray],
                valid: np.ndarray, truth_t_s: np.ndarray, truth: dict[str, np.ndarray],
                title: str) -> Path:
    """Write one PNG to ``path``: a subplot per force group (FORCE_GROUPS), each column's
    truth dashed and its estimate solid in the same colour; the estimate is drawn only on
    the steps where its validity bit is set, and the steps where the group's bit is clear
    are shaded grey. Columns missing from ``estimates`` or ``truth`` are left out. Returns
    ``path``."""
    return plot_methods(path, {"estimate": Estimate(t_s, estimates, valid)}, truth_t_s, truth,
                        title)


def plot_methods(path: Path, methods: Mapping[str, Estimate], truth_t_s: np.ndarray,
                 truth: dict[str, np.ndarray], title: str) -> Path:
    """Write one PNG to ``path``: a subplot per force group (FORCE_GROUPS), each column's
    truth dashed and each method's estimate in the same colour, one line style per method
    (:data:`METHOD_STYLES`, in ``methods`` order, labelled with its name); an estimate is
    drawn only on the steps where its validity bit is set, and the steps where the first
    method's group bit is clear are shaded grey. Columns missing from an estimate or the
    truth are left out. Returns ``path``."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
        from matplotlib.figure import Figure  # noqa: PLC0415
    except ImportError:
        raise PlotsUnavailableError(MATPLOTLIB_MISSING) from None

    height = 2.3 * len(FORCE_GROUPS) + 0.6
    fig = Figure(figsize=(11.0, height))
    FigureCanvasAgg(fig)
    # fixed margins (a constrained layout took half of a plot's time, and the matrix draws
    # one per scenario, car, tyre, noise and case)
    fig.subplots_adjust(left=0.08, right=0.985, top=1.0 - 0.75 / height, bottom=0.5 / height,
                        hspace=0.32)
    axes = fig.subplots(len(FORCE_GROUPS), 1, sharex=True, squeeze=False)[:, 0]
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    first = next(iter(methods.values()), None)
    for ax, (group_title, columns) in zip(axes, FORCE_GROUPS, strict=True):
        bit = FORCE_BITS[columns[0]]
        if first is not None:
            bits = np.asarray(first.valid).astype(np.int64)
            for start, end in _invalid_spans(np.asarray(first.t_s, dtype=np.float64),
                                             (bits & bit) == 0):
                ax.axvspan(start, end, color="0.85", linewidth=0)
        for colour, column in zip(colours, columns, strict=False):
            symbol = FORCE_SYMBOLS[column]
            if column in truth:
                ax.plot(truth_t_s, truth[column], color=colour, linestyle="--",
                        linewidth=1.0, label=f"{symbol} truth")
            for k, (name, est) in enumerate(methods.items()):
                if column not in est.estimates:
                    continue
                bits = np.asarray(est.valid).astype(np.int64)
                shown = np.where((bits & FORCE_BITS[column]) != 0,
                                 np.asarray(est.estimates[column], dtype=np.float64), np.nan)
                ax.plot(np.asarray(est.t_s, dtype=np.float64), shown, color=colour,
                        linestyle=METHOD_STYLES[k % len(METHOD_STYLES)], linewidth=1.2,
                        label=f"{symbol} {name}")
        ax.set_title(group_title, fontsize=9, loc="left")
        ax.set_ylabel("N")
        ax.grid(True, linewidth=0.3)
        ax.legend(fontsize=7, loc="upper right", ncols=2)
    axes[-1].set_xlabel("t [s]   (grey: estimate flagged invalid)")
    fig.suptitle(title, fontsize=11)
    path = Path(path)
    fig.savefig(path, format="png", dpi=90)
    return path
