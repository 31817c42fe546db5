"""The ``tireforce`` command line.

Exit codes: 0 success, 2 a bad configuration or bad arguments (one line per problem on
stderr, never a traceback), 1 any other failure.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from tireforce import __version__
from tireforce.config import ConfigError, check_file, load_config
from tireforce.demo import FORCES, run_demo
from tireforce.estimator.outputs import VALID_ALL
from tireforce.logs.frames import LogError
from tireforce.replay import format_summary, load_estimates_db, load_replay_profile, replay_log
from tireforce.synthetic import MANOEUVRES

log = logging.getLogger("tireforce")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIG = 2

_TABLE_FORCES = ("fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear", "fz_fl", "fz_fr", "fz_rl",
                 "fz_rr")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tireforce",
        description="Real-time tire force estimation from CAN-bus signals (RLS, AVEC 2014).",
    )
    parser.add_argument("--version", action="version", version=f"tireforce {__version__}")
    parser.add_argument("--log-level", default="WARNING",
                        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="logging level on stderr (default: WARNING)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser(
        "demo", help="run the estimator over a built-in synthetic manoeuvre, beside the truth")
    demo.add_argument("--config", type=Path, required=True, help="top-level configuration file")
    demo.add_argument("--manoeuvre", default="demo", choices=sorted(MANOEUVRES),
                      help="built-in manoeuvre (default: demo)")
    demo.add_argument("--every", type=float, default=1.0, metavar="S",
                      help="print a row every S seconds (default: 1)")

    replay = sub.add_parser(
        "replay", help="replay candump/ASC/BLF logs through the estimator",
        description="Replay logs of a drive: frames -> estimator -> estimate frames and a CSV. "
                    "Several logs are processed one after the other, each with a fresh "
                    "estimator.")
    replay.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                        help="candump -L text (.log, .log.gz), .asc or .blf")
    replay.add_argument("--config", type=Path, required=True, help="top-level configuration")
    replay.add_argument("--csv", type=Path, metavar="OUT.csv",
                        help="one row per step; with several logs OUT.<log name>.csv each")
    replay.add_argument("--out-log", type=Path, metavar="OUT.log",
                        help="the estimate frames as a candump -L log (likewise per log)")
    replay.add_argument("--realtime", action="store_true",
                        help="pace the replay with the log's timing")
    replay.add_argument("--channel", metavar="NAME",
                        help="replay the frames of this channel only (default: the profile's "
                             "log_channel; 'all' for every channel). ASC and BLF logs number "
                             "their channels ('0', '1', ...)")

    check = sub.add_parser(
        "check-config", help="validate configuration files (top-level, vehicle or tuning)",
        description="Validate files without running anything; a top-level file is checked "
                    "with every file it names (vehicle, tuning, signal profile and its DBC).")
    check.add_argument("files", type=Path, nargs="+", metavar="FILE",
                       help="a top-level, vehicle or tuning YAML file (told apart by keys)")
    return parser


def _cmd_demo(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.every <= 0:
        print(f"tireforce demo: --every: {args.every}: must be > 0", file=sys.stderr)
        return EXIT_CONFIG
    man = MANOEUVRES[args.manoeuvre]()
    log.info("demo %s with %s and %s", man.name, config.vehicle_path, config.tuning_path)
    rows, errors = run_demo(config, man, args.every)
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


def _cmd_replay(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    profile = load_replay_profile(config)
    estimates_db = load_estimates_db(config)
    channel = "profile" if args.channel is None else (None if args.channel == "all"
                                                      else args.channel)
    status = EXIT_OK
    csvs = _outputs(args.csv, args.logs)
    out_logs = _outputs(args.out_log, args.logs)
    for log_path, csv_path, out_log in zip(args.logs, csvs, out_logs, strict=True):
        try:
            result = replay_log(config, profile, estimates_db, log_path, csv_path, out_log,
                                args.realtime, progress=True, channel=channel)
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
            if written is not None:
                print(f"  {kind}: {written}")
        if result.error:
            print(f"tireforce replay: {result.error} (the frames before it were replayed)",
                  file=sys.stderr)
            status = EXIT_CONFIG
    return status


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


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "replay":
            return _cmd_replay(args)
        return _cmd_check_config(args)
    except ConfigError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
