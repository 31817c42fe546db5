"""The ``tireforce`` command line.

Exit codes: 0 success, 2 a bad configuration or bad arguments (one line per problem on
stderr, never a traceback), 1 any other failure. ``replay``: 2 also for a log that is
missing, not a log, empty or without frames (no outputs for the first three), or damaged --
bad lines or broken BLF objects skipped, or broken off -- (the outputs hold everything that
could be read; each damage is one line with its position); 0 only when every log was
replayed whole. ``replay`` and ``run``: 3 (:data:`EXIT_NOTHING_ESTIMATED`) when nothing was
estimated -- no frame of the profile's messages, no step, or no output group valid on any
step -- with what and the likely causes on stderr (:mod:`tireforce.diagnosis`).
"""

from __future__ import annotations

import argparse
import errno
import logging
import math
import os
import signal
import sys
import tempfile
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from tireforce import __version__
from tireforce.config import (
    CANTOOLS_DATABASE_LOGGER,
    ConfigError,
    ConfigProblem,
    FrameIdClashFilter,
    check_file,
    check_frame_ids,
    load_config,
)
from tireforce.limits import file_id

if TYPE_CHECKING:
    from tireforce.daemon.service import EarlyStop
    from tireforce.params import TireforceConfig

# Each command imports what it needs when it runs (the simulator, numpy, the daemon, the
# validation, the fleet extra): `tireforce replay` starts without the others (_parser).

log = logging.getLogger("tireforce")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIG = 2
EXIT_INTERRUPTED = 130
EXIT_NOTHING_ESTIMATED = 3
"""replay, run: nothing was estimated (:data:`tireforce.diagnosis.EXIT_NOTHING_ESTIMATED`,
which says why; a test checks they agree)."""
EXIT_SOME_FAILED = 3
"""batch: some logs failed or were damaged, or the batch was stopped."""

_TABLE_FORCES = ("fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear", "fz_fl", "fz_fr", "fz_rl",
                 "fz_rr")


_LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def _seed(text: str) -> int:
    """A seed of the simulator's noise: a whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= 0")
    return value


def _seeds(text: str) -> list[int]:
    """Seeds of ``validate``: N or a range A-B (both included, A <= B), whole numbers >= 0."""
    first, dash, last = text.partition("-")
    try:
        low = int(first)
        high = int(last) if dash else low
    except ValueError:
        low = high = -1
    if low < 0 or high < low:
        raise argparse.ArgumentTypeError(
            f"{text!r}: must be a whole number >= 0 or a range A-B of them (A <= B)")
    return list(range(low, high + 1))


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= 1")
    return value


REFERENCE_PAGES = ("profile", "config", "cli", "csv", "frames", "bits", "exit-codes")
"""The pages of ``tireforce reference`` (the keys of :data:`tireforce.reference_pages.PAGES`,
named here so that the parser does not import it; a test checks they agree)."""

COMMANDS = ("demo", "replay", "run", "check-config", "simulate", "validate", "batch",
            "reference")


def _command_of(argv: list[str]) -> str:
    """The command named on a command line (the first word that is one, after the options
    before it: ``--log-level`` takes a value), or "" (none: ``--help``, ``--version``, a
    mistake that argparse reports)."""
    after_option = False
    for word in argv:
        if after_option:
            after_option = False
        elif word == "--log-level":
            after_option = True
        elif word in COMMANDS:
            return word
        elif not word.startswith("-"):
            return ""
    return ""


EXIT_CODES: dict[str, tuple[tuple[int, str], ...]] = {
    "": (
        (EXIT_OK, "success"),
        (EXIT_FAILURE, "a failure: an output that cannot be written, or any other"),
        (EXIT_CONFIG, "a bad configuration or argument (one line per problem on stderr, never a "
            "traceback)"),
    ),
    "demo": (
        (EXIT_OK, "the drive streamed and estimated, the plot written"),
        (EXIT_FAILURE, "frames lost on the bus, or the plot that --plot names cannot be written"),
        (EXIT_CONFIG, "a bad configuration or argument, or a bus that cannot be opened"),
        (EXIT_INTERRUPTED, "interrupted (Ctrl-C)"),
    ),
    "replay": (
        (EXIT_OK, "every log replayed whole (or stopped by a signal, said on stderr) and something "
            "estimated"),
        (EXIT_FAILURE, "an output that cannot be written, or another failure"),
        (EXIT_CONFIG, "a bad configuration or argument, a log missing, not a log, empty or damaged "
            "(lines or BLF objects skipped, or broken off: its outputs hold all that could be "
            "read); the other logs still run"),
        (EXIT_NOTHING_ESTIMATED, "a log replayed but nothing estimated: no frame of the "
            "profile's messages (another car or bus; another channel: stderr names it and "
            "--channel), all of them rejected (the top reason), no step, or no output group "
            "valid on any step (stderr says why)"),
    ),
    "run": (
        (EXIT_OK, "stopped by a signal after estimating"),
        (EXIT_FAILURE, "an output that cannot be opened"),
        (EXIT_CONFIG, "a bad configuration or argument, or a bus that cannot be opened "
            "(stderr says why), or another daemon on the same bus or output (its PID named)"),
        (EXIT_NOTHING_ESTIMATED, "stopped, but nothing estimated: no frame of the profile's "
            "messages, all rejected, or no output valid on any step (stderr says why)"),
    ),
    "check-config": (
        (EXIT_OK, "every file valid (warnings on stderr)"),
        (EXIT_FAILURE, "any other failure"),
        (EXIT_CONFIG, "one line per problem, FILE: KEY: VALUE: RULE"),
    ),
    "batch": (
        (EXIT_OK, "every log ok or up to date"),
        (EXIT_FAILURE, "any other failure"),
        (EXIT_CONFIG, "a bad manifest, configuration or argument (nothing run)"),
        (EXIT_SOME_FAILED, "some logs failed or were damaged (see the summary), or the batch "
            "was stopped"),
    ),
}
"""The exit codes of every command ("": of the commands not listed), the one source of
their ``--help`` epilogs and of docs/reference/exit-codes.md."""


def _epilog(command: str) -> str:
    return "exit codes: " + "; ".join(f"{code} {text}" for code, text in EXIT_CODES[command])


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; of the commands, only ``command``'s arguments are added (every command's
    with None, none with ""): each command's imports (the simulator, numpy, the daemon,
    ...) are made only for it; the others' names and one-line helps are there for --help."""
    parser = argparse.ArgumentParser(
        prog="tireforce",
        description="Real-time tire force estimation from CAN-bus signals (RLS, AVEC 2014).",
        epilog=_epilog("") + "; 3 (replay, run) nothing estimated, "
               "(batch) some logs failed: see each command's --help",
    )
    parser.add_argument("--version", action="version", version=f"tireforce {__version__}")
    parser.add_argument("--log-level", choices=_LOG_LEVELS,
                        help="logging level on stderr (default: WARNING; INFO for run)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser(
        "demo", help="stream a simulated drive over python-can's virtual bus through the "
                     "estimator, estimates beside the truth",
        description="A simulated drive is sent as the car's CAN frames over python-can's "
                    "virtual bus at accelerated speed and estimated by the same pipeline "
                    "as a replay: a live table of estimates and truth, then the accuracy "
                    "and a plot. --synthetic runs the estimator on a synthetic manoeuvre's "
                    "signals instead (no frames, no bus).",
        epilog=_epilog("demo"))
    if command in (None, "demo"):
        _args_demo(demo)

    replay = sub.add_parser(
        "replay", help="replay candump/ASC/BLF logs through the estimator",
        description="Replay logs of a drive: frames -> estimator -> estimate frames and a CSV. "
                    "Several logs are processed one after the other, each with a fresh "
                    "estimator.",
        epilog=_epilog("replay"))
    if command in (None, "replay"):
        _args_replay(replay)

    run = sub.add_parser(
        "run", help="the live daemon: estimate from a CAN bus, send the estimates on it",
        description="Read the profile's frames from a CAN bus (python-can, opened with "
                    "exactly these arguments: no can.conf, no environment), step the "
                    "estimator at the tuning's rate on the monotonic clock and send the "
                    "estimate frames. SIGTERM, SIGINT or SIGHUP: finish the step, close the logs "
                    "and the bus, exit 0. systemd notify (READY, WATCHDOG, STATUS, STOPPING) "
                    "when $NOTIFY_SOCKET is set.",
        epilog=_epilog("run"))
    if command in (None, "run"):
        _args_run(run)

    check = sub.add_parser(
        "check-config", help="validate configuration files (top-level, vehicle or tuning)",
        description="Validate files without running anything; a top-level file is checked "
                    "with every file it names (vehicle, tuning, signal profile and its DBC).",
        epilog=_epilog("check-config"))
    if command in (None, "check-config"):
        _args_check_config(check)

    sim = sub.add_parser(
        "simulate", help="simulate a scenario: the car's CAN log and the true forces")
    if command in (None, "simulate"):
        _args_simulate(sim)

    val = sub.add_parser(
        "validate", help="compare the estimator with the simulator's truth: a report",
        description="Simulate each scenario per car (--config), tyre, noise preset and seed "
                    "and replay its frames through the pipeline per method with the nominal "
                    "estimator and with each perturbed one; write DIR/report.md (the methods "
                    "side by side), DIR/metrics.json and a PNG per scenario, car, tyre, noise "
                    "preset and case.")
    if command in (None, "validate"):
        _args_validate(val)

    batch = sub.add_parser(
        "batch", help="replay many logs as Dask tasks into a Parquet dataset (tireforce[fleet])",
        description="Replay every log of a manifest (CSV or YAML: log path or glob, the car's "
                    "configuration, optional vehicle, drive and metadata) or of a directory "
                    "(--map SUBDIR=CONFIG) exactly as `tireforce replay` does, one Dask task "
                    "per log, on a LocalCluster of this machine (workers = cores) or on "
                    "--scheduler. Writes OUT/estimates/vehicle=V/drive=D/part-0.parquet "
                    "(one row per step, the CSV's columns) and OUT/summary.parquet (one row "
                    "per log). A log already done with the same content, configuration and "
                    "tireforce is not run again.",
        epilog=_epilog("batch"))
    if command in (None, "batch"):
        _args_batch(batch)

    ref = sub.add_parser(
        "reference", help="print or write a reference page generated from the code "
                          "(docs/reference/)",
        description="Print a reference page, generated from the code or file that is its "
                    "source (src/tireforce/reference_pages.py): " + ", ".join(REFERENCE_PAGES)
                    + "; 'all' with --out writes every one as DIR/NAME.md (docs/reference/ "
                    "holds them, checked by a test).")
    if command in (None, "reference"):
        ref.add_argument("what", choices=[*REFERENCE_PAGES, "all"], metavar="PAGE",
                         help="the page: " + ", ".join(REFERENCE_PAGES) + ", or all")
        ref.add_argument("--out", type=Path, metavar="DIR",
                         help="write DIR/PAGE.md instead of printing (all: every page)")

    for name, each in sub.choices.items():  # every command takes it after its name too
        each.add_argument("--log-level", choices=_LOG_LEVELS, default=argparse.SUPPRESS,
                             help="as before the command (default: "
                                  + ("INFO" if name == "run" else "WARNING") + ")")
    return parser


def _args_demo(demo: argparse.ArgumentParser) -> None:
    from tireforce.live_demo import DEFAULT_SCENARIO, DEFAULT_SPEEDUP, ROW_INTERVAL_S
    from tireforce.sim import SCENARIOS
    from tireforce.synthetic import MANOEUVRES

    demo.add_argument("--config", type=Path, required=True, help="top-level configuration file")
    source = demo.add_mutually_exclusive_group()
    source.add_argument("--scenario", choices=sorted(SCENARIOS), metavar="NAME",
                        help=f"simulated scenario (default: {DEFAULT_SCENARIO}): "
                             + ", ".join(sorted(SCENARIOS)))
    source.add_argument("--synthetic", choices=sorted(MANOEUVRES), metavar="MANOEUVRE",
                        help="the estimator on a synthetic manoeuvre without the bus: "
                             + ", ".join(sorted(MANOEUVRES)))
    demo.add_argument("--speedup", type=float, metavar="X",
                      help=f"sim seconds per wall second (default: {DEFAULT_SPEEDUP:g}; "
                           "'inf': as fast as possible)")
    demo.add_argument("--seed", type=_seed, metavar="N", help="the simulation's seed (default: 0)")
    demo.add_argument("--plot", type=Path, metavar="PATH",
                      help="the PNG of estimates and truth (default: <scenario>.png in a "
                           "new private directory of the temp dir, tireforce-demo-XXXXXXXX)")
    demo.add_argument("--every", type=float, metavar="S",
                      help=f"print a row every S seconds of the drive (default: "
                           f"{ROW_INTERVAL_S:g}, with --synthetic 1)")


def _args_replay(replay: argparse.ArgumentParser) -> None:
    replay.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                        help="candump -L text (.log, .log.gz), .asc or .blf")
    replay.add_argument("--config", type=Path, required=True, help="top-level configuration")
    replay.add_argument("--csv", type=Path, metavar="OUT.csv",
                        help="one row per step; with several logs OUT.<log name>.csv each")
    replay.add_argument("--out-log", type=Path, metavar="OUT.log",
                        help="the estimate frames as a candump -L log (likewise per log)")
    replay.add_argument("--realtime", action="store_true",
                        help="pace the replay with the log's timing")
    replay.add_argument("--steps-from", type=Path, metavar="RUN.csv",
                        help="step at the times of a `tireforce run --csv` (with its bus "
                             "faults) instead of the fixed grid: that run's --in-log "
                             "replayed so gives its CSV and estimate frames again (one log)")
    replay.add_argument("--channel", metavar="NAME", action="append",
                        help="replay the frames of this channel only (default: the profile's "
                             "log_channel; 'all' for every channel). ASC and BLF logs number "
                             "their channels from 0: '0' and 'can0' are the same channel, "
                             "'1' and 'can1', ... A profile with buses: takes each message "
                             "from its bus's channel; BUS=CHANNEL (repeatable) gives a bus "
                             "another channel in this log")


def _args_run(run: argparse.ArgumentParser) -> None:
    from tireforce.daemon.options import STATS_INTERVAL_S

    run.add_argument("--config", type=Path, required=True, help="top-level configuration")
    run.add_argument("--interface", metavar="NAME",
                     help="python-can interface: socketcan, virtual, udp_multicast, ... "
                          "(default: the configuration's bus.interface)")
    run.add_argument("--channel", metavar="NAME",
                     help="the interface's channel: can0, vcan0, a multicast group, ... "
                          "(default: bus.channel)")
    run.add_argument("--bitrate", type=int, metavar="BIT/S",
                     help="passed to the interface (default: bus.bitrate; SocketCAN takes "
                          "the link's)")
    run.add_argument("--bus-option", action="append", metavar="KEY=VALUE",
                     help="an interface keyword argument (repeatable; VALUE a YAML scalar), "
                          "over bus.options")
    run.add_argument("--bus", action="append", metavar="NAME=INTERFACE:CHANNEL",
                     help="a profile with buses: the interface and channel of its bus NAME "
                          "(repeatable, one per bus; replaces bus.buses.NAME)")
    run.add_argument("--estimates-bus", metavar="NAME",
                     help="a profile with buses: the bus the estimate frames are sent on "
                          "(default: bus.estimates)")
    run.add_argument("--csv", type=Path, metavar="OUT.csv",
                     help="one row per step, the replay's columns (t: the monotonic clock)")
    run.add_argument("--out-log", type=Path, metavar="OUT.log",
                     help="every step's estimate frames as a candump -L log")
    run.add_argument("--in-log", type=Path, metavar="IN.log",
                     help="every frame fed to the estimator (after the receive filters), "
                          "as a candump -L log stamped on the step clock (t of --csv)")
    run.add_argument("--force", action="store_true",
                     help="run even where another tireforce run holds the bus or an output "
                          "(a warning instead of the refusal)")
    run.add_argument("--socketcan-io", choices=("raw", "python-can"), default="raw",
                     help="on socketcan: the lean raw socket (batch receive with kernel stamps "
                     "and filters, no reader thread; the default) or python-can's bus")
    run.add_argument("--stats-interval", type=float, default=STATS_INTERVAL_S, metavar="S",
                     help=f"seconds between statistics lines (default: {STATS_INTERVAL_S:g})")


def _args_check_config(check: argparse.ArgumentParser) -> None:
    check.add_argument("files", type=Path, nargs="+", metavar="FILE",
                       help="a top-level, vehicle or tuning YAML file (told apart by keys)")


def _args_simulate(sim: argparse.ArgumentParser) -> None:
    from tireforce.sim import DEFAULT_NOISE, DEFAULT_TIRE, NOISE_PRESETS, SCENARIOS, TIRES

    sim.description = ("Simulate SCENARIO with the configuration's vehicle; write "
                       "DIR/SCENARIO.log (candump -L, the frames of the profile's DBC as the "
                       "car sends them) and DIR/SCENARIO.truth.csv (the replay CSV's columns, "
                       "true values). Deterministic for a seed. Scenarios: "
                       + ", ".join(SCENARIOS))
    sim.add_argument("scenario", metavar="SCENARIO", help="one of " + ", ".join(SCENARIOS))
    sim.add_argument("--config", type=Path, required=True, help="top-level configuration")
    sim.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="directory of the outputs (created)")
    sim.add_argument("--seed", type=_seed, default=0, metavar="N",
                     help="the sensor noise's seed (default: 0)")
    sim.add_argument("--noise", choices=list(NOISE_PRESETS), default=DEFAULT_NOISE,
                     metavar="PRESET", help="the sensor-noise preset: "
                     + ", ".join(NOISE_PRESETS) + f" (default: {DEFAULT_NOISE})")
    sim.add_argument("--tire", choices=list(TIRES), default=DEFAULT_TIRE, metavar="NAME",
                     help="the tyre set: " + ", ".join(TIRES) + f" (default: {DEFAULT_TIRE})")


def _args_validate(val: argparse.ArgumentParser) -> None:
    from tireforce.params import METHODS
    from tireforce.sim import DEFAULT_NOISE, DEFAULT_TIRE, NOISE_PRESETS, SCENARIOS, TIRES
    from tireforce.validation.perturb import ALL_SENSITIVITY, SENSITIVITY_CASES

    val.add_argument("--config", type=Path, required=True, action="append", metavar="CFG",
                     help="top-level configuration: a car, simulated as it is and estimated "
                          "with it (repeatable: each car in turn)")
    val.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="directory of the report (created)")
    val.add_argument("--scenario", action="append", metavar="NAME",
                     help="a scenario (repeatable; default: all of " + ", ".join(SCENARIOS)
                          + ")")
    val.add_argument("--noise", action="append", choices=list(NOISE_PRESETS), metavar="PRESET",
                     help="a sensor-noise preset (repeatable; default: " + DEFAULT_NOISE
                          + "): " + ", ".join(NOISE_PRESETS))
    val.add_argument("--tire", action="append", choices=list(TIRES), metavar="NAME",
                     help="a tyre set (repeatable; default: " + DEFAULT_TIRE + "): "
                          + ", ".join(TIRES))
    val.add_argument("--method", action="append", choices=list(METHODS), metavar="NAME",
                     help="an estimation method, the tuning's method: (repeatable; default: "
                          "every one, " + ", ".join(METHODS) + "; the first is the reference "
                          "of the NRMSE ratios)")
    val.add_argument("--perturb", action="append", metavar="KEY=VALUE",
                     help="one extra case with the estimator's vehicle changed: KEY a vehicle "
                          "parameter, VALUE absolute (mass_kg=1400) or relative "
                          "(mass_kg=x0.85); repeatable, all together one case")
    val.add_argument("--sensitivity", action="append", metavar="NAME",
                     help="a sensitivity case of the paper (repeatable): "
                          + ", ".join(SENSITIVITY_CASES) + f", or {ALL_SENSITIVITY}")
    val.add_argument("--case-config", action="append", type=Path, metavar="CFG",
                     help="one extra case per file: the estimator configured by another "
                          "top-level file (e.g. config/tireforce_engine.yaml, the engine's "
                          "torque estimate as torque source); the simulated car stays that "
                          "of --config (with one --config only)")
    val.add_argument("--seed", type=_seeds, action="append", metavar="N|A-B",
                     help="the simulator's seed, or a range of them (repeatable; default: 0); "
                          "the report gives the worst over them and each one")
    val.add_argument("--jobs", type=_jobs, default=1, metavar="N",
                     help="processes the matrix runs in (default: 1; the machine's cores at "
                          "most are useful)")


def _args_batch(batch: argparse.ArgumentParser) -> None:
    batch.add_argument("source", type=Path, metavar="MANIFEST|DIR",
                       help="a manifest (.csv, .yaml) or a directory of sub-directories of "
                            "logs (with --map)")
    batch.add_argument("--out", type=Path, required=True, metavar="DIR",
                       help="the dataset's directory (new, empty, or an earlier batch's)")
    batch.add_argument("--map", action="append", metavar="SUBDIR=CONFIG",
                       help="with a directory: the configuration of the sub-directories "
                            "named SUBDIR (a name or an fnmatch pattern; repeatable, the "
                            "first match wins)")
    batch.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://HOST:PORT); default: a "
                            "LocalCluster on 127.0.0.1")
    batch.add_argument("--workers", type=_jobs, metavar="N",
                       help="LocalCluster worker processes (default: the cores)")
    batch.add_argument("--memory-limit", metavar="SIZE",
                       help="LocalCluster memory per worker, e.g. 2GiB (default: Dask's, "
                            "the memory divided among the workers)")
    batch.add_argument("--force", action="store_true",
                       help="replay every log again, even those up to date")
    batch.add_argument("--dry-run", action="store_true",
                       help="validate the manifest and every configuration, list the work "
                            "and what would run, run nothing")


def _cmd_demo(args: argparse.Namespace) -> int:
    from tireforce.demo import FORCES, run_demo
    from tireforce.estimator.outputs import VALID_ALL
    from tireforce.synthetic import MANOEUVRES

    if args.every is not None and not args.every > 0:
        print(f"tireforce demo: --every: {args.every}: must be > 0", file=sys.stderr)
        return EXIT_CONFIG
    if args.synthetic is None:
        return _demo_over_bus(args)
    bus_only = [f"--{name}" for name in ("speedup", "seed", "plot")
                if getattr(args, name) is not None]
    if bus_only:
        print(f"tireforce demo: {', '.join(bus_only)}: not with --synthetic", file=sys.stderr)
        return EXIT_CONFIG
    config = load_config(args.config)
    every_s = 1.0 if args.every is None else args.every
    man = MANOEUVRES[args.synthetic]()
    log.info("demo %s with %s and %s", man.name, config.vehicle_path, config.tuning_path)
    rows, errors = run_demo(config, man, every_s)
    symbols = {c: s for c, s, _ in FORCES}
    print(f"tireforce demo: {man.description}")
    print(f"vehicle {config.vehicle.name!r} ({config.vehicle_path}), tuning {config.tuning_path}")
    print("each cell: estimate / truth [N]; '*' = that output is flagged invalid at this step")
    header = f"{'t [s]':>6} {'mode':<11}" + "".join(f"{symbols[c]:>14}" for c in _TABLE_FORCES)
    print(header)
    bits = {c: b for c, _, b in FORCES}
    for row in rows:
        cells = []
        for c in _TABLE_FORCES:
            flag = " " if row.valid & bits[c] else "*"
            cells.append(f"{row.estimate[c]:>6.0f}/{row.truth[c]:<6.0f}{flag}")
        print(f"{row.t_s:>6.2f} {row.mode:<11}" + "".join(f"{x:>14}" for x in cells))
    print()
    print("errors over the steps where each output is valid:")
    print(f"{'force':<6}{'valid':>8}{'RMS error [N]':>15}{'max error [N]':>15}"
          f"{'RMS truth [N]':>15}{'NRMSE':>9}")
    for e in errors:
        nrmse = e.rms_error_n / e.rms_truth_n if e.rms_truth_n > 0 else float("nan")
        print(f"{e.symbol:<6}{e.valid_share:>8.0%}{e.rms_error_n:>15.2f}{e.max_error_n:>15.2f}"
              f"{e.rms_truth_n:>15.1f}{nrmse:>9.2%}")
    if rows and rows[-1].valid & VALID_ALL != VALID_ALL:
        log.warning("not every output is valid at the end of the manoeuvre (valid=%#x)",
                    rows[-1].valid)
    return EXIT_OK


def _demo_over_bus(args: argparse.Namespace) -> int:
    from tireforce.live_demo import (
        DEFAULT_SCENARIO,
        DEFAULT_SPEEDUP,
        ROW_INTERVAL_S,
        format_row,
        run_live_demo,
        summary_lines,
        table_header,
        write_plot,
    )
    from tireforce.sim import SCENARIOS
    from tireforce.validation.plots import PlotsUnavailableError

    speedup = DEFAULT_SPEEDUP if args.speedup is None else args.speedup
    if not speedup > 0:
        print(f"tireforce demo: --speedup: {speedup}: must be > 0", file=sys.stderr)
        return EXIT_CONFIG
    config = load_config(args.config)
    scenario = DEFAULT_SCENARIO if args.scenario is None else args.scenario
    plot: Path | None = args.plot  # default: a private new directory (made only to plot)
    pace = "as fast as possible" if math.isinf(speedup) else f"at {speedup:g}x real time"
    print(f"tireforce demo: {SCENARIOS[scenario]} ({scenario}), streamed as CAN frames over "
          f"python-can's virtual bus {pace}")
    print(f"vehicle {config.vehicle.name!r} ({config.vehicle_path}), tuning {config.tuning_path}")
    print("each cell: estimate / truth [N]; '*' = that output is flagged invalid at this step")
    print(table_header(), flush=True)
    try:
        result = run_live_demo(config, scenario, speedup=speedup,
                               seed=0 if args.seed is None else args.seed,
                               row_interval_s=ROW_INTERVAL_S if args.every is None
                               else args.every,
                               on_row=lambda row: print(format_row(row), flush=True))
    except KeyboardInterrupt:
        print("tireforce demo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print()
    for line in summary_lines(result):
        print(line)
    status = EXIT_OK
    if result.frames_lost:
        print(f"tireforce demo: {result.frames_lost} frames were lost on the bus",
              file=sys.stderr)
        status = EXIT_FAILURE
    try:
        if plot is None:
            plot = Path(tempfile.mkdtemp(prefix="tireforce-demo-")) / f"{scenario}.png"
        print(f"plot: {write_plot(result, plot)}")
    except PlotsUnavailableError as exc:
        print(f"tireforce demo: no plot: {exc}", file=sys.stderr)
        if args.plot is not None:
            status = EXIT_FAILURE
    except OSError as exc:
        print(f"tireforce demo: no plot: {exc}", file=sys.stderr)
        status = EXIT_FAILURE
    return status


def _outputs(path: Path | None, logs: list[Path]) -> list[Path | None]:
    """The output path of each log: ``path`` for one log, ``OUT.<log name>.<ext>`` for
    several, with an index in front when two logs have the same name."""
    if path is None:
        return [None] * len(logs)
    if len(logs) == 1:
        return [path]
    names = [log.name.split(".")[0] for log in logs]
    if len(set(names)) != len(names):
        names = [f"{i + 1:02d}-{n}" for i, n in enumerate(names)]
    return [path.with_name(f"{path.stem}.{n}{path.suffix}") for n in names]


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
"""The signals that stop a replay as a requested stop (SIGHUP: the terminal or the ssh
session went away)."""


def _cmd_replay(args: argparse.Namespace, own_process: bool = False) -> int:
    """SIGTERM, SIGINT and SIGHUP stop the replay before its next step: the outputs are complete
    (whole steps, flushed and closed), the summary says where it stopped, a line on stderr
    says that it was stopped, and the exit status is that of the replay up to there (0: a
    requested stop is a normal end, as for ``tireforce run``); a signal after the last step
    changes nothing. As the process's own command (``own_process``)
    both signals are ignored once the replay is over (the interpreter's shutdown puts the
    default action back for Python handlers, and a SIGTERM then would end the process with
    -15 after it had done everything); called by another program (``main(argv)``, the
    tests) the previous handlers are put back."""
    from tireforce.logs.source import clear_interrupt, interrupt_blocked_read
    from tireforce.replay import STOP

    STOP.signum = 0
    clear_interrupt()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        STOP.signum = signum
        interrupt_blocked_read(signum)  # a FIFO's open or read that blocks ends now

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    try:
        status, cut_short = _replay_logs(args)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_IGN if own_process else handler)
    if cut_short:
        print(f"tireforce replay: stopped by {signal.Signals(STOP.signum).name}; the outputs "
              "hold every step up to the stop", file=sys.stderr)
    return status


def _replay_logs(args: argparse.Namespace) -> tuple[int, bool]:
    """The exit status; whether a signal cut the replay short (a log not replayed whole)."""
    from tireforce.diagnosis import EXIT_NOTHING_ESTIMATED
    from tireforce.logs.frames import LogError
    from tireforce.replay import (
        STOP,
        format_summary,
        load_estimates_db,
        load_replay_profile,
        read_step_times,
        replay_channels,
        replay_log,
    )

    config = load_config(args.config)
    profile = load_replay_profile(config)
    estimates_db = load_estimates_db(config)
    check_frame_ids(config, profile, estimates_db)
    channel = replay_channels(args.channel, profile)
    steps = None
    if args.steps_from is not None:
        if len(args.logs) != 1:
            raise ConfigError([ConfigProblem("tireforce replay", "--steps-from",
                                             str(args.steps_from),
                                             "takes one log (the run's --in-log)")])
        steps = read_step_times(args.steps_from)
    status = EXIT_OK
    csvs = _outputs(args.csv, args.logs)
    out_logs = _outputs(args.out_log, args.logs)
    inputs = _config_inputs(config, profile)
    inputs["--steps-from"] = args.steps_from
    inputs.update({f"LOG {log}": log for log in args.logs})
    for csv_path, out_log in zip(csvs, out_logs, strict=True):
        _check_distinct("tireforce replay", {**inputs, "--csv": csv_path, "--out-log": out_log})
    for log_path, csv_path, out_log in zip(args.logs, csvs, out_logs, strict=True):
        if STOP.signum:
            return status, True
        if _empty_file(log_path):  # nothing to replay: no outputs, like a file that is no log
            print(f"tireforce replay: {log_path}: empty file (0 bytes)", file=sys.stderr)
            status = EXIT_CONFIG
            continue
        try:
            result = replay_log(config, profile, estimates_db, log_path, csv_path, out_log,
                                args.realtime, progress=True, channel=channel, steps=steps)
        except LogError as exc:
            print(f"tireforce replay: {exc}", file=sys.stderr)
            status = EXIT_CONFIG
            continue
        except OSError as exc:
            print(f"tireforce replay: {exc}", file=sys.stderr)
            status = EXIT_FAILURE
            continue
        for line in format_summary(result):
            print(line)
        for kind, written in (("csv", csv_path), ("estimate frames", out_log)):
            if written is not None and result.opened:
                print(f"  {kind}: {written}")
        if result.write_errors:  # each logged with its option and file
            print(f"tireforce replay: {log_path}: {result.write_errors} output(s) could not be "
                  "written to the end (cut back to their last whole step)", file=sys.stderr)
            status = EXIT_FAILURE
        if result.stopped_by:  # the outputs hold the steps up to the signal
            return status, True
        after_last = result.clock.after_last_step
        if after_last:
            print(f"tireforce replay: {log_path}: {after_last} frames after the last step of "
                  f"--steps-from {args.steps_from} (fed, never stepped): the steps are not "
                  "this log's run", file=sys.stderr)
            status = EXIT_CONFIG
        if result.error:
            print(f"tireforce replay: {result.error} (the frames before it were replayed)",
                  file=sys.stderr)
            status = EXIT_CONFIG
        elif not result.frames and not STOP.signum:
            print(f"tireforce replay: {log_path}: no CAN frames in the log", file=sys.stderr)
            status = EXIT_CONFIG
        if result.nothing and result.frames:  # never silent: what, and the likely causes
            print(f"tireforce replay: {log_path}: {result.nothing[0]}", file=sys.stderr)
            for line in result.nothing[1:]:
                print(line, file=sys.stderr)
            if status == EXIT_OK:
                status = EXIT_NOTHING_ESTIMATED
        if result.bad_lines:  # each reported where it was (the first 20), the rest replayed
            status = EXIT_CONFIG
    return status, False


def _empty_file(path: Path) -> bool:
    try:
        return path.is_file() and path.stat().st_size == 0
    except OSError:
        return False  # the reader reports it


def _config_inputs(config: TireforceConfig, profile: Any) -> dict[str, Path | None]:
    """Every file of a configuration, by what names it: an output may be none of them."""
    return {"--config": config.path, "vehicle": config.vehicle_path,
            "tuning": config.tuning_path, "profile": config.profile_path,
            "estimates_dbc": config.estimates_dbc_path,
            "the profile's dbc": getattr(profile, "dbc_path", None)}


def _check_distinct(where: str, files: dict[str, Path | None]) -> None:
    """No output may be an input or another output (the file would be overwritten or
    interleaved): a ConfigError, one line, naming both. Files are the same when they have
    the same device and inode (a hard link, a symbolic link, ``/dev/fd/N``), or, for one
    that does not exist yet, the same resolved path."""
    seen: dict[object, str] = {}
    for name, path in files.items():
        if path is None:
            continue
        keys = _file_keys(path)
        for key in keys:
            if key in seen and seen[key] != name:
                raise ConfigError([ConfigProblem(where, name, str(path),
                                                 f"the same file as {seen[key]}")])
        for key in keys:
            seen.setdefault(key, name)


def _file_keys(path: Path) -> list[object]:
    """What makes two paths the same file: the resolved path, and device and inode."""
    keys: list[object] = [path.resolve()]
    ident = file_id(path)
    if ident is not None:
        keys.append(ident)
    return keys


def _check_outputs(where: str, inputs: dict[str, Path], outputs: dict[str, Path]) -> None:
    """No output may be an input (as :func:`_check_distinct`; the inputs may share files:
    two cars' configurations name one tuning file)."""
    seen: dict[object, str] = {}
    for name, path in inputs.items():
        for key in _file_keys(path):
            seen.setdefault(key, name)
    for name, path in outputs.items():
        for key in _file_keys(path):
            if key in seen:
                raise ConfigError([ConfigProblem(where, name, str(path),
                                                 f"the same file as the input {seen[key]}")])


def _cmd_run(args: argparse.Namespace) -> int:
    from tireforce.daemon.journal import configure_logging
    from tireforce.daemon.service import EarlyStop, install_signal_handlers

    configure_logging(args.log_level, os.environ, sys.stderr)
    early = EarlyStop()  # a stop while starting: kept for the daemon, not a kill
    restore = install_signal_handlers(early)
    try:
        return _run_daemon_command(args, early)
    finally:
        restore()


def _run_daemon_command(args: argparse.Namespace, early: EarlyStop) -> int:
    from tireforce.daemon.lock import RunLocks, lock_dir
    from tireforce.daemon.notify import Notifier
    from tireforce.daemon.options import RunOptions, resolve_bus, resolve_buses
    from tireforce.daemon.service import run_daemon
    from tireforce.diagnosis import EXIT_NOTHING_ESTIMATED
    from tireforce.replay import load_estimates_db, load_replay_profile

    if not args.stats_interval > 0:
        print(f"tireforce run: --stats-interval: {args.stats_interval}: must be > 0",
              file=sys.stderr)
        return EXIT_CONFIG
    _check_distinct("tireforce run", {"--config": args.config, "--csv": args.csv,
                                      "--out-log": args.out_log, "--in-log": args.in_log})
    config = load_config(args.config)
    profile = load_replay_profile(config)
    buses, estimates_bus = resolve_buses(
        config, profile, args.bus or [], args.estimates_bus,
        any(v for v in (args.interface, args.channel, args.bitrate, args.bus_option)))
    bus = (dict(buses)[estimates_bus] if buses else
           resolve_bus(config, args.interface, args.channel, args.bitrate,
                       args.bus_option or []))
    estimates_db = load_estimates_db(config)
    check_frame_ids(config, profile, estimates_db)
    _check_distinct("tireforce run", {**_config_inputs(config, profile), "--csv": args.csv,
                                      "--out-log": args.out_log, "--in-log": args.in_log})
    options = RunOptions(bus=bus, csv_path=args.csv, out_log_path=args.out_log,
                         in_log_path=args.in_log,
                         stats_interval_s=args.stats_interval, buses=buses,
                         estimates_bus=estimates_bus, socketcan_io=args.socketcan_io)
    try:
        locks = RunLocks(lock_dir(os.environ))
        for one in [p for _, p in buses] or [bus]:
            locks.take(f"bus {one.interface}:{one.channel}",
                       f"bus {one.interface} {one.channel}", args.force)
        for flag, path in (("--csv", args.csv), ("--out-log", args.out_log),
                           ("--in-log", args.in_log)):
            if path is not None:  # by its inode (a hard link is the same file): made now
                os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC, 0o644))
                ident = file_id(path)
                key = f"inode {ident[0]}:{ident[1]}" if ident else f"file {path.resolve()}"
                locks.take(f"{flag} {path}", key, args.force)
    except OSError as exc:  # a lock directory or an output that cannot be made
        print(f"tireforce run: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    try:
        daemon = run_daemon(config, profile, estimates_db, options,
                            Notifier.from_environ(os.environ), early)
    except OSError as exc:
        print(f"tireforce run: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    finally:
        locks.release()
    if daemon.nothing:  # never silent: what, and the likely causes
        where = ", ".join(f"{p.interface}:{p.channel}" for _, p in buses or [("", bus)])
        print(f"tireforce run: {where}: {daemon.nothing[0]}",
              file=sys.stderr)
        for line in daemon.nothing[1:]:
            print(line, file=sys.stderr)
        return EXIT_NOTHING_ESTIMATED
    return EXIT_OK



def _cmd_batch(args: argparse.Namespace) -> int:
    try:
        from tireforce.fleet import batch  # the optional extra
        from tireforce.fleet.manifest import (
            directory_jobs,
            load_manifest,
            parse_map_option,
        )
    except ImportError as exc:
        print(f"tireforce batch: needs the fleet extra (pip install 'tireforce[fleet]'): "
              f"{exc}", file=sys.stderr)
        return EXIT_FAILURE
    if args.source.is_dir():
        if not args.map:
            raise ConfigError([ConfigProblem("tireforce batch", "--map", str(args.source),
                                             "a directory needs --map SUBDIR=CONFIG")])
        try:
            mapping = [parse_map_option(text) for text in args.map]
        except ValueError as exc:
            raise ConfigError([ConfigProblem("tireforce batch", "--map", "", str(exc))]) from None
        jobs = directory_jobs(args.source, mapping, "tireforce batch")
    else:
        if args.map:
            raise ConfigError([ConfigProblem("tireforce batch", "--map", str(args.source),
                                             "only with a directory (a manifest names the "
                                             "configurations)")])
        jobs = load_manifest(args.source)
    the_plan = batch.plan(jobs, args.out, force=args.force)
    inputs = batch.input_files(the_plan)
    if not args.source.is_dir():
        inputs["manifest"] = args.source
    _check_outputs("tireforce batch", inputs, batch.output_files(the_plan, args.out))
    if args.dry_run:
        for line in batch.plan_lines(the_plan):
            print(line)
        return EXIT_OK
    stop_signals = (signal.SIGTERM, signal.SIGHUP)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, on_signal) for sig in stop_signals}
    result: Any = None
    try:
        with batch.open_output(args.out):
            bar = batch.progress_bar(len(the_plan.to_run))
            if not the_plan.to_run:
                result = batch.run_plan(the_plan, None, args.out)
            else:
                with batch.open_client(args.scheduler, args.workers,
                                       args.memory_limit) as client:
                    result = batch.run_plan(the_plan, client, args.out, on_result=bar)
    except KeyboardInterrupt as exc:
        print(f"tireforce batch: stopped by {exc or 'SIGINT'}; the summary holds every log "
              "finished, the rest run on the next batch", file=sys.stderr)
        return EXIT_SOME_FAILED
    except OSError as exc:  # the output, its lock, the scheduler (unreachable: OSError)
        print(f"tireforce batch: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for line in batch.result_lines(result, args.out):
        print(line)
    return EXIT_SOME_FAILED if result.failed else EXIT_OK


def _cmd_check_config(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for path in args.files:
        try:
            kind = check_file(path)
        except ConfigError as exc:
            for problem in exc.problems:
                print(problem, file=sys.stderr)
            status = EXIT_CONFIG
        else:
            print(f"{path}: ok ({kind})")
    return status


def _cmd_simulate(args: argparse.Namespace) -> int:
    from tireforce.sim import SCENARIOS, simulate, write_log, write_truth_csv

    if args.scenario not in SCENARIOS:
        print(f"tireforce simulate: {args.scenario!r}: unknown scenario (one of "
              + ", ".join(SCENARIOS) + ")", file=sys.stderr)
        return EXIT_CONFIG
    config = load_config(args.config)
    log_path = args.out / f"{args.scenario}.log"
    truth_path = args.out / f"{args.scenario}.truth.csv"
    try:  # the output directory first: no minutes of simulation for a path that fails
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"tireforce simulate: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    result = simulate(args.scenario, config, args.seed, noise=args.noise, tire=args.tire)
    try:
        write_log(result, log_path)
        write_truth_csv(result, truth_path)
    except OSError as exc:
        print(f"tireforce simulate: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    span_s = result.frames[-1][0] - result.frames[0][0] if result.frames else 0.0
    print(f"{args.scenario}: {result.description}")
    print(f"  noise {args.noise}, tyre {args.tire}, seed {args.seed}")
    print(f"  {len(result.frames)} frames over {span_s:.2f} s: {log_path}")
    print(f"  {len(result.truth_t_s)} truth rows: {truth_path}")
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    from tireforce.params import METHODS
    from tireforce.sim import DEFAULT_NOISE, DEFAULT_TIRE, SCENARIOS
    from tireforce.validation.perturb import config_case, perturbation_case, sensitivity_cases
    from tireforce.validation.plots import PlotsUnavailableError
    from tireforce.validation.report import summary_lines as validation_summary_lines
    from tireforce.validation.run import ValidationError, validate

    scenarios = list(dict.fromkeys(args.scenario or SCENARIOS))
    for name in scenarios:
        if name not in SCENARIOS:
            print(f"tireforce validate: --scenario: {name!r}: unknown scenario (one of "
                  + ", ".join(SCENARIOS) + ")", file=sys.stderr)
            return EXIT_CONFIG
    cases = sensitivity_cases(args.sensitivity or [])
    if args.perturb:
        cases.append(perturbation_case(args.perturb))
    cases.extend(config_case(load_config(path)) for path in args.case_config or [])
    cars = [load_config(path) for path in args.config]
    seeds = [seed for group in args.seed or [[0]] for seed in group]
    try:
        result = validate(cars, scenarios, cases, args.out, seeds=seeds,
                          noises=args.noise or [DEFAULT_NOISE], tires=args.tire or [DEFAULT_TIRE],
                          methods=args.method or list(METHODS), jobs=args.jobs, progress=True)
    except (PlotsUnavailableError, ValidationError, OSError) as exc:
        print(f"tireforce validate: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    for path in result.files:
        print(f"wrote {path}")
    print()
    for line in validation_summary_lines(result):
        print(line)
    return EXIT_OK


_STDOUT_ERRORS = frozenset({errno.EPIPE, errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO})


def _cmd_reference(args: argparse.Namespace) -> int:
    from tireforce.reference_pages import PAGES

    names = list(PAGES) if args.what == "all" else [args.what]
    if args.out is None:
        if len(names) > 1:
            print("tireforce reference: all: needs --out DIR", file=sys.stderr)
            return EXIT_CONFIG
        sys.stdout.write(PAGES[names[0]]())
        return EXIT_OK
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        for name in names:
            path = args.out / f"{name}.md"
            path.write_text(PAGES[name]())
            print(path)
    except OSError as exc:
        print(f"tireforce reference: --out: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """The command; a standard output that cannot be written (``> /dev/full``, a closed
    pipe: ``| head -2``) is one line on stderr and exit 1, never a traceback."""
    try:
        status = _main(argv)
        sys.stdout.flush()
    except OSError as exc:
        if exc.filename is not None or exc.errno not in _STDOUT_ERRORS:
            raise
        _quiet_stdout()
        print(f"tireforce: standard output: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILURE
    return status


def _quiet_stdout() -> None:
    """stdout to /dev/null, so that the interpreter's flush at exit fails no more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def _main(argv: list[str] | None) -> int:
    args = _parser(_command_of(sys.argv[1:] if argv is None else argv)).parse_args(argv)
    if args.log_level is None:
        args.log_level = "INFO" if args.command == "run" else "WARNING"
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(levelname)s %(name)s: %(message)s")
    cantools_log = logging.getLogger(CANTOOLS_DATABASE_LOGGER)
    if not any(isinstance(f, FrameIdClashFilter) for f in cantools_log.filters):
        cantools_log.addFilter(FrameIdClashFilter())  # reported as a configuration error
    try:
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "replay":
            return _cmd_replay(args, own_process=argv is None)
        if args.command == "validate":
            return _cmd_validate(args)
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "batch":
            return _cmd_batch(args)
        if args.command == "reference":
            return _cmd_reference(args)
        return _cmd_check_config(args)
    except ConfigError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
