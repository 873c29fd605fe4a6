"""Names and units shared by every layer: design variables, metrics, result columns.

This module sits at the bottom of the package (it imports nothing of ours), so the
config validator, the metric definitions and the result writers all spell a name the
same way (docs/model.md, "Names in result files").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

#: Per-corner design variables, in the order of the design vector ``p``.
DESIGN_NAMES: tuple[str, ...] = ("Kf", "Kr", "Cf", "Cr")
DESIGN_UNITS: dict[str, str] = {"Kf": "N/m", "Kr": "N/m", "Cf": "N s/m", "Cr": "N s/m"}
#: Length of the design vector ``p``.
N_DESIGN = len(DESIGN_NAMES)


#: An expression of a model's outputs: ``(y, W) -> [terms]`` with ``y`` the outputs by
#: name (CasADi symbols or numbers) and ``W`` the static tyre load of each axle (N).
Terms = Callable[[Mapping[str, Any], tuple[float, float]], list]


@dataclass(frozen=True)
class MetricInfo:
    """One metric: what it is, how it is computed from the model's outputs, how it may be
    used. The one definition that the optimiser, the simulator's report, the result
    files' headers and the figures' labels all read.

    Attributes
    ----------
    unit : str
        SI unit of the value.
    description : str
        One line for tables and the README.
    kind : {"rms", "peak", "floor", "design"}
        ``rms``: ``sqrt(1/T integral c dt)`` of the single term ``c`` (an RK4 quadrature);
        ``peak``: ``max |s|`` over every sample of every term ``s``; ``floor``: ``min s``
        over them; ``design``: a function of the design alone (no simulation).
    terms : Terms, optional
        The integrand (``rms``) or the signals (``peak``, ``floor``).
    continuous : bool
        A peak of a signal continuous in time (a position): its node values need no
        one-sided pair.
    objective : bool
        Whether the metric may be minimised (it is a "smaller is better" quantity).
    label : str
        Short name for axis labels ("body acceleration RMS").
    """

    unit: str
    description: str
    kind: str
    terms: Terms | None = None
    continuous: bool = False
    objective: bool = True
    label: str = ""

    def axis(self, name: str) -> str:
        """An axis label with name and unit: ``body acceleration RMS a_rms [m/s^2]``."""
        return f"{self.label or self.description} {name} [{self.unit}]"


def _load(y: Mapping[str, Any], W: tuple[float, float]) -> list:
    """Total tyre load of each axle (N): static plus dynamic."""
    return [W[0] + y["T_f"], W[1] + y["T_r"]]


#: Every metric the package computes, by its result-file name; a new metric is one entry.
METRICS: dict[str, MetricInfo] = {
    "a_rms": MetricInfo("m/s^2", "RMS body heave acceleration at the CG (comfort)", "rms",
                        lambda y, W: [y["zdd"] ** 2], label="body acceleration RMS"),
    "l_rms": MetricInfo("-", "RMS dynamic tyre load / static load, mean of axles (handling)",
                        "rms", lambda y, W: [((y["T_f"] / W[0]) ** 2
                                              + (y["T_r"] / W[1]) ** 2) / 2],
                        label="dyn. tyre load RMS / static"),
    "d_max": MetricInfo("m", "peak suspension deflection, both axles", "peak",
                        lambda y, W: [y["d_f"], y["d_r"]], continuous=True,
                        label="peak suspension deflection"),
    "rms_thetadd": MetricInfo("rad/s^2", "RMS body pitch acceleration", "rms",
                              lambda y, W: [y["thetadd"] ** 2], label="pitch acceleration RMS"),
    "rms_defl": MetricInfo("m", "RMS suspension deflection, mean of axles", "rms",
                           lambda y, W: [(y["d_f"] ** 2 + y["d_r"] ** 2) / 2],
                           label="suspension deflection RMS"),
    "peak_zdd": MetricInfo("m/s^2", "peak |body heave acceleration|", "peak",
                           lambda y, W: [y["zdd"]], label="peak body acceleration"),
    "peak_thetadd": MetricInfo("rad/s^2", "peak |body pitch acceleration|", "peak",
                               lambda y, W: [y["thetadd"]], label="peak pitch acceleration"),
    "min_tyre_load": MetricInfo("N", "smallest total tyre load of an axle (< 0: lift-off)",
                                "floor", _load, objective=False,
                                label="smallest axle tyre load"),
    "static_defl_f": MetricInfo("m", "static front spring deflection W_f / (2 Kf)", "design",
                                label="static deflection front"),
    "static_defl_r": MetricInfo("m", "static rear spring deflection W_r / (2 Kr)", "design",
                                label="static deflection rear"),
    "sag_f": MetricInfo("m", "static drop of the body at the front axle under the payload "
                        "(against the vehicle without it)", "design", objective=False,
                        label="static sag front"),
    "sag_r": MetricInfo("m", "static drop of the body at the rear axle under the payload "
                        "(against the vehicle without it)", "design", objective=False,
                        label="static sag rear"),
    "sag_pitch": MetricInfo("rad", "static pitch change under the payload, nose down "
                            "(sag_f - sag_r) / L", "design", objective=False,
                            label="static pitch change"),
    "f_bounce": MetricInfo("Hz", "body bounce natural frequency (undamped, ride rates)",
                           "design", objective=False, label="bounce frequency"),
    "f_pitch": MetricInfo("Hz", "body pitch natural frequency (undamped, ride rates)",
                          "design", objective=False, label="pitch frequency"),
}


def of_kind(kind: str) -> tuple[str, ...]:
    """The metrics of one kind, in registry order."""
    return tuple(k for k, m in METRICS.items() if m.kind == kind)


#: Metrics that are a maximum of |signal| over time (limited from above only) and the
#: one that is a minimum (limited from below only).
PEAK_METRICS: tuple[str, ...] = of_kind("peak")
FLOOR_METRICS: tuple[str, ...] = of_kind("floor")

#: The three metrics of docs/model.md's default objective, in order.
DEFAULT_OBJECTIVES: tuple[str, ...] = ("a_rms", "l_rms", "d_max")
OBJECTIVE_METRICS: tuple[str, ...] = tuple(k for k, v in METRICS.items() if v.objective)
