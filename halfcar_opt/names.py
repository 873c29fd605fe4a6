"""Names and units shared by every layer: design variables, metrics, result columns.

This module sits at the bottom of the package (it imports nothing of ours), so the
config validator, the metric definitions and the result writers all spell a name the
same way (MODEL.md, "Names in result files").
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
    """

    unit: str
    description: str
    objective: bool = True


#: Every metric the package computes, by its result-file name.
METRICS: dict[str, MetricInfo] = {
    "a_rms": MetricInfo("m/s^2", "RMS body heave acceleration at the CG (comfort)"),
    "l_rms": MetricInfo("-", "RMS dynamic tyre load / static load, mean of axles (handling)"),
    "d_max": MetricInfo("m", "peak suspension deflection, both axles"),
    "rms_thetadd": MetricInfo("rad/s^2", "RMS body pitch acceleration"),
    "rms_defl": MetricInfo("m", "RMS suspension deflection, mean of axles"),
    "peak_zdd": MetricInfo("m/s^2", "peak |body heave acceleration|"),
    "peak_thetadd": MetricInfo("rad/s^2", "peak |body pitch acceleration|"),
    "min_tyre_load": MetricInfo("N", "smallest total tyre load of an axle (< 0: lift-off)",
                                objective=False),
    "static_defl_f": MetricInfo("m", "static front spring deflection W_f / (2 Kf)"),
    "static_defl_r": MetricInfo("m", "static rear spring deflection W_r / (2 Kr)"),
    "f_bounce": MetricInfo("Hz", "body bounce natural frequency (undamped, ride rates)",
                           objective=False),
    "f_pitch": MetricInfo("Hz", "body pitch natural frequency (undamped, ride rates)",
                          objective=False),
}

#: Metrics that are a maximum of |signal| over time (limited from above only) and the
#: one that is a minimum (limited from below only).
PEAK_METRICS: tuple[str, ...] = ("d_max", "peak_zdd", "peak_thetadd")
FLOOR_METRICS: tuple[str, ...] = ("min_tyre_load",)

#: The three metrics of MODEL.md's default objective, in order.
DEFAULT_OBJECTIVES: tuple[str, ...] = ("a_rms", "l_rms", "d_max")
OBJECTIVE_METRICS: tuple[str, ...] = tuple(k for k, v in METRICS.items() if v.objective)
