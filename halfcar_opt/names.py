"""Names and units shared by every layer: design variables, metrics, result columns.

This module sits at the bottom of the package (it imports nothing of ours), so the
config validator, the metric definitions and the result writers all spell a name the
same way (docs/model.md, "Names in result files").
"""

from __future__ import annotations

from dataclasses import dataclass

#: Per-corner design variables, in the order of the design vector ``p``.
DESIGN_NAMES: tuple[str, ...] = ("Kf", "Kr", "Cf", "Cr")
DESIGN_UNITS: dict[str, str] = {"Kf": "N/m", "Kr": "N/m", "Cf": "N s/m", "Cr": "N s/m"}


@dataclass(frozen=True)
class MetricInfo:
    """What a metric is and how it may be used.

    Attributes
    ----------
    unit : str
        SI unit of the value.
    description : str
        One line for tables and the README.
    objective : bool
        Whether the metric may be minimised (it is a "smaller is better" quantity).
    label : str
        Short name for axis labels ("body acceleration RMS").
    """

    unit: str
    description: str
    objective: bool = True
    label: str = ""

    def axis(self, name: str) -> str:
        """An axis label with name and unit: ``body acceleration RMS a_rms [m/s^2]``."""
        return f"{self.label or self.description} {name} [{self.unit}]"


#: Every metric the package computes, by its result-file name.
METRICS: dict[str, MetricInfo] = {
    "a_rms": MetricInfo("m/s^2", "RMS body heave acceleration at the CG (comfort)",
                        label="body acceleration RMS"),
    "l_rms": MetricInfo("-", "RMS dynamic tyre load / static load, mean of axles (handling)",
                        label="dyn. tyre load RMS / static"),
    "d_max": MetricInfo("m", "peak suspension deflection, both axles",
                        label="peak suspension deflection"),
    "rms_thetadd": MetricInfo("rad/s^2", "RMS body pitch acceleration",
                              label="pitch acceleration RMS"),
    "rms_defl": MetricInfo("m", "RMS suspension deflection, mean of axles",
                           label="suspension deflection RMS"),
    "peak_zdd": MetricInfo("m/s^2", "peak |body heave acceleration|",
                           label="peak body acceleration"),
    "peak_thetadd": MetricInfo("rad/s^2", "peak |body pitch acceleration|",
                               label="peak pitch acceleration"),
    "min_tyre_load": MetricInfo("N", "smallest total tyre load of an axle (< 0: lift-off)",
                                objective=False, label="smallest axle tyre load"),
    "static_defl_f": MetricInfo("m", "static front spring deflection W_f / (2 Kf)",
                                label="static deflection front"),
    "static_defl_r": MetricInfo("m", "static rear spring deflection W_r / (2 Kr)",
                                label="static deflection rear"),
    "f_bounce": MetricInfo("Hz", "body bounce natural frequency (undamped, ride rates)",
                           objective=False, label="bounce frequency"),
    "f_pitch": MetricInfo("Hz", "body pitch natural frequency (undamped, ride rates)",
                          objective=False, label="pitch frequency"),
}

#: Metrics that are a maximum of |signal| over time (limited from above only) and the
#: one that is a minimum (limited from below only).
PEAK_METRICS: tuple[str, ...] = ("d_max", "peak_zdd", "peak_thetadd")
FLOOR_METRICS: tuple[str, ...] = ("min_tyre_load",)

#: The three metrics of docs/model.md's default objective, in order.
DEFAULT_OBJECTIVES: tuple[str, ...] = ("a_rms", "l_rms", "d_max")
OBJECTIVE_METRICS: tuple[str, ...] = tuple(k for k, v in METRICS.items() if v.objective)
