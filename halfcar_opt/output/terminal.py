"""What the command line prints: metric tables, the accuracy line, the front's summary."""

from __future__ import annotations

import sys
import time

import numpy as np

from halfcar_opt.config.config import Config
from halfcar_opt.names import DESIGN_UNITS, is_metric, metric_info
from halfcar_opt.study.results import ParetoRun
from halfcar_opt.study.views import RIDE_RULES, ride_rules

REPORTED = ("a_rms", "l_rms", "d_max", "peak_zdd", "peak_thetadd", "min_tyre_load", "t_air",
            "static_defl_f", "static_defl_r", "f_bounce", "f_pitch")


def reported(cfg: Config) -> tuple[str, ...]:
    """The metrics a terminal table shows: :data:`REPORTED`, then those the config's
    objective uses (say the ISO 2631-1 ones)."""
    used = [k for k, w in cfg.optimize.weights.items() if w > 0]
    return tuple(dict.fromkeys((*REPORTED, *used)))


def say(quiet: bool, text: str) -> None:
    """Print ``text`` unless ``quiet``."""
    if not quiet:
        print(text, flush=True)


def warn(warnings: list[str]) -> None:
    """Each warning on its own line on stderr."""
    for w in warnings:
        print(f"halfcar-opt: warning: {w}", file=sys.stderr, flush=True)


def metric_table(columns: dict[str, dict[str, float]], names: tuple[str, ...],
                 change: bool = False) -> str:
    """A small text table: one row per design variable / metric, one column per run.

    With ``change``, a last column gives the change from the first run to the last (%).
    """
    heads = list(columns)
    lines = [f"{'':24s}" + "".join(f"{h:>14s}" for h in heads)
             + (f"{'change':>10s}" if change else "")]
    for n in names:
        unit = DESIGN_UNITS.get(n) or (metric_info(n).unit if is_metric(n) else "-")
        row = [columns[h].get(n) for h in heads]
        cells = "".join(f"{v:14.5g}" if v is not None else f"{'-':>14s}" for v in row)
        if change and row[0] and row[-1] is not None:
            cells += f"{100 * (row[-1] - row[0]) / abs(row[0]):+9.1f}%"
        lines.append(f"{n + ' [' + unit + ']':24s}{cells}")
    return "\n".join(lines)


def accuracy_line(acc: dict) -> str:
    """One line: the step, how it was chosen, the worst estimated metric error."""
    how = f"auto for tol {acc['tol']:g}" if acc["auto"] else "from the config"
    if acc["refinements"]:
        how += f", refined {acc['refinements']}x after the optimum's check"
    err = acc["estimated_error"]
    worst = max(err, key=err.get) if err else None
    est = (f"estimated error {err[worst]:.1e} ({worst}) at the {acc['checked_at']}"
           if worst else "no grid-dependent metric")
    flag = "" if acc["meets_tol"] else f"  ABOVE tol {acc['tol']:g}"
    return f"grid: dt {acc['dt'] * 1e3:g} ms ({how}); {est}{flag}"


def modes_line(label: str, modes: dict[str, dict], metrics: dict[str, float]) -> str:
    """The modes of a design on one line, then the ride rules it breaks
    (:func:`~halfcar_opt.study.views.ride_rules`)."""
    text = f"modes ({label}): " + "; ".join(
        f"{n.replace('_', ' ')} {m['f_Hz']:.3g} Hz, zeta {m['zeta']:.2f}"
        for n, m in modes.items())
    broken = [f"{r['metric']} {r['value']:.3g} (rule: {r['rule']})"
              for r in ride_rules(metrics) if not r["met"]]
    rules = "; ".join(dict.fromkeys(rule for *_, rule in RIDE_RULES))
    return text + ("\n  outside the ride rules: " + "; ".join(broken) if broken else
                   f"\n  within the ride rules ({rules})")


def front_lines(prun: ParetoRun) -> list[str]:
    """The sweep in two lines: points, front, hypervolume; the knee's design and values
    (saying whether those are relative load-case aggregates or SI)."""
    front = prun.front
    ok = sum(r["success"] for r in prun.records)
    again = sum("polished_from" in r for r in prun.records)
    redo = (f"; {again} of them solved again from a better neighbour, failed ones "
            "included" if again else "")
    out = [f"Pareto: {len(prun.records)} points ({ok} solved{redo}), {len(front.ids)} on "
           f"the front; hypervolume {front.hypervolume:.6g} against "
           f"{np.round(front.reference, 6)}"]
    knee = prun.knee
    if knee is not None:
        kind = " (objectives relative to the baseline)" if prun.baseline.relative else ""
        out.append(f"knee (balanced design){kind}: "
                   + ", ".join(f"{n} {v:.5g}" for n, v in knee.items()))
    return out


class StatusLine:
    """One updating line on a terminal (stderr): the phase and IPOPT's last iteration.

    Each update overwrites the line, and :meth:`done` clears it before anything else is
    printed (a table, or an error's one line). Off a terminal (a log, CI, a pipe) it
    shows nothing: a bad input is still one line there, and a log is not flooded.
    """

    def __init__(self, quiet: bool) -> None:
        self.quiet, self.tty = quiet, sys.__stderr__.isatty()
        self.name, self.t0, self.width = "", time.perf_counter(), 0

    @property
    def live(self) -> bool:
        """Whether iterations are shown (a terminal, not quiet)."""
        return self.tty and not self.quiet

    def _show(self, text: str) -> None:
        line = f"{self.name}: {text}" if text else self.name
        line = f"[{time.perf_counter() - self.t0:5.0f} s] {line}"
        pad = max(self.width - len(line), 0)
        self.width = len(line)
        sys.__stderr__.write("\r" + line + " " * pad)
        sys.__stderr__.flush()

    def phase(self, name: str) -> None:
        """A new phase (building, solving, refining, simulating, drawing)."""
        self.name = name
        if self.live:
            self._show("")

    def iteration(self, text: str) -> None:
        """An IPOPT iteration's line (shown on a terminal only)."""
        if self.tty and not self.quiet:
            self._show(text)

    def done(self) -> None:
        """End the updating line (before the tables are printed)."""
        if self.tty and not self.quiet and self.width:
            sys.__stderr__.write("\r" + " " * self.width + "\r")
            sys.__stderr__.flush()
            self.width = 0

