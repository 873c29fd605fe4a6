"""Command line: ``halfcar-opt [run|simulate|pareto] CONFIG``. Thin: load, run, write, exit.

Exit codes: 0 success, 1 the solver failed (the bundle says how), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ConfigError, load_config

COMMANDS = ("run", "simulate", "pareto")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="halfcar-opt",
        description="Choose a half-car's passive springs and dampers. "
        "'halfcar-opt CONFIG' runs the whole study (baseline, optimum, Pareto sweep if "
        "configured); 'simulate' runs the vehicle's own design only; 'pareto' the sweep.")
    ap.add_argument("command", nargs="?", default="run", choices=COMMANDS,
                    help="what to run (default: run)")
    ap.add_argument("config", type=Path, help="YAML study config")
    ap.add_argument("--out", type=Path, default=None,
                    help="bundle folder (default: <output>/<name>/, baseline/ for simulate)")
    ap.add_argument("--csv-every", type=int, default=1, metavar="N",
                    help="write every N-th grid node to timeseries.csv (the input kinks are "
                    "always kept; default 1: all)")
    ap.add_argument("--workers", type=int, default=None, metavar="N",
                    help="sweep: worker processes (default: the number of cores)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS",
                    help="sweep: run on a Dask scheduler at ADDRESS, or 'local' for a "
                    "LocalCluster here (needs the dask extra)")
    ap.add_argument("--resume", action="store_true",
                    help="sweep: keep the points an interrupted run finished")
    ap.add_argument("--quiet", action="store_true", help="print only errors")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfcar-opt`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    # 'halfcar-opt configs/x.yaml' is 'halfcar-opt run configs/x.yaml'
    if argv and argv[0] not in COMMANDS and not argv[0].startswith("-"):
        argv = ["run", *argv]
    args = _parser().parse_args(argv)
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"halfcar-opt: error: {exc}", file=sys.stderr)
        return 2
    from . import app  # heavy imports (CasADi, matplotlib) only after the config is good
    from .sweep import SweepError

    try:
        return app.COMMANDS[args.command](cfg, args.out, quiet=args.quiet,
                                          csv_every=max(1, args.csv_every),
                                          workers=args.workers, dask=args.dask,
                                          resume=args.resume)
    except ConfigError as exc:  # found while building (e.g. a malformed road table)
        print(f"halfcar-opt: error: {exc}", file=sys.stderr)
        return 2
    except SweepError as exc:
        print(f"halfcar-opt: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("halfcar-opt: interrupted; finished bundles are intact (a sweep continues "
              "with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
