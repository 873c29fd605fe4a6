"""Command line: ``halfcar-opt [run|simulate|pareto|warm] CONFIG`` and ``halfcar-opt
report BUNDLE``. Thin: parse, load, run, exit.

Exit codes: 0 success, 1 the solver failed (the bundle says how), 2 bad input (a config
value, an option or the output folder; nothing is written), 130 interrupted.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from halfcar_opt._version import __version__
from halfcar_opt.config.config import ConfigError, load_config
from halfcar_opt.errors import SweepError
from halfcar_opt.output.drawing import Drawer

EPILOG = """\
exit codes: 0 success; 1 IPOPT did not succeed (the bundle is still written and says
so) or a sweep cannot go on; 2 bad input: a config value, an option or the output
folder (one line naming it; nothing is written); 130 interrupted (SIGINT/SIGTERM;
finished bundles are intact and a sweep continues with --resume).

Config keys, units and defaults: README.md, section "Config reference"; the model,
its sign conventions and the metrics: docs/model.md."""

#: The subcommands: (help, options beyond CONFIG, --out and --quiet).
COMMANDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "run": ("baseline, optimum and (with a pareto: section) the sweep -> "
            "<output>/<name>/", ("csv", "sweep")),
    "simulate": ("the vehicle's own design only -> <output>/<name>-simulate/", ("csv",)),
    "pareto": ("the Pareto sweep alone (default: a_rms, l_rms, d_max; 25 points) -> "
               "<output>/<name>-pareto/", ("sweep",)),
    "report": ("rebuild BUNDLE/report.html from the bundle's own files", ("bundle",)),
    "warm": ("compile the kernels a study of CONFIG runs on, now, into the kernel cache "
             "(a first run then runs compiled; writes nothing else)", ("warm",)),
}


def _count(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 2, like a config error
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="halfcar-opt", epilog=EPILOG,
                 formatter_class=argparse.RawDescriptionHelpFormatter,
                 description="Choose a half-car's passive springs and dampers by optimal "
                 "control (CasADi RK4 multiple shooting + IPOPT). 'halfcar-opt CONFIG' is "
                 "'halfcar-opt run CONFIG'.")
    ap.add_argument("--version", action="version", version=f"halfcar-opt {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (text, extras) in COMMANDS.items():
        sp = sub.add_parser(name, help=text, description=f"halfcar-opt {name}: {text}",
                            epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
        if "bundle" in extras:
            sp.add_argument("config", type=Path, metavar="BUNDLE",
                            help="a bundle folder halfcar-opt wrote")
            sp.add_argument("--quiet", action="store_true", help="print only errors")
            continue
        sp.add_argument("config", type=Path, help="YAML study config")
        if "warm" in extras:
            sp.add_argument("--quiet", action="store_true", help="print only the summary")
            continue
        sp.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="bundle folder (default as above); it must not exist, be empty "
                        "or be a bundle halfcar-opt wrote")
        if "csv" in extras:
            sp.add_argument("--csv-every", type=_count, default=1, metavar="N",
                            help="write every N-th grid node to timeseries.csv (the input "
                            "kinks are always kept; default 1: all)")
        if "sweep" in extras:
            sp.add_argument("--workers", type=_count, default=None, metavar="N",
                            help="sweep: worker processes (default: the number of cores)")
            sp.add_argument("--dask", default=None, metavar="ADDRESS",
                            help="sweep: run on a Dask scheduler at ADDRESS, or 'local' for "
                            "a LocalCluster here (needs the dask extra)")
            sp.add_argument("--resume", action="store_true",
                            help="sweep: keep the points an interrupted run journalled in "
                            "<bundle>.journal.jsonl beside the bundle")
        sp.add_argument("--quiet", action="store_true", help="print only warnings and errors")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfcar-opt`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # 'halfcar-opt configs/x.yaml' is 'halfcar-opt run configs/x.yaml'
    if argv and argv[0] not in COMMANDS and not argv[0].startswith("-"):
        near = difflib.get_close_matches(argv[0], COMMANDS, n=1)
        if near and not Path(argv[0]).exists():  # a misspelt command, not a config
            print(f"halfcar-opt: error: unknown command {argv[0]!r} (did you mean "
                  f"{near[0]!r}?); commands: {', '.join(COMMANDS)} (see --help)",
                  file=sys.stderr)
            return 2
        argv = ["run", *argv]
    args = vars(_parser().parse_args(argv))
    from halfcar_opt import interrupt

    command, path = args.pop("command"), args.pop("config")
    with interrupt.installed():  # SIGINT and SIGTERM: one KeyboardInterrupt, exit 130
        try:
            if command == "report":  # a bundle, not a config: no CasADi needed
                from halfcar_opt.output.report import rebuild_report

                return rebuild_report(path, **args)
            cfg = load_config(path)
            if command == "warm":
                from halfcar_opt import commands as app

                return app.warm(cfg, **args)
            # the figures' processes, forked before CasADi is loaded: they import
            # matplotlib on the other core while this one computes
            with Drawer() as drawer:
                from halfcar_opt import (
                    commands as app,  # heavy imports (CasADi) only after the config is good
                )

                commands = {"run": app.run, "simulate": app.simulate, "pareto": app.pareto}
                code = commands[command](cfg, args.pop("out"), drawer=drawer, **args)
            app.compile_note(path, args.get("quiet", False))
            return code
        except ConfigError as exc:  # the config, an option, the output folder
            print(f"halfcar-opt: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("halfcar-opt: interrupted; finished bundles are intact (a sweep continues "
                  "with --resume)", file=sys.stderr)
            return 130
        except SweepError as exc:
            print(f"halfcar-opt: error: {exc}", file=sys.stderr)
            return 1

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
