"""Names and units shared by every layer: design variables, metrics, result columns.

This module sits at the bottom of the package (it imports nothing of ours), so the
config validator, the metric definitions and the result writers all spell a name the
same way (docs/model.md, "Names in result files").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

#: Per-corner design variables, in the order of the design vector ``p``.
DESIGN_NAMES: tuple[str, ...] = ("Kf", "Kr", "Cf", "Cr")
#: The dampers' rebound/compression ratios, design variables where ``optimize.bounds``
#: lists them; they then follow :data:`DESIGN_NAMES` in ``p``.
RATIO_NAMES: tuple[str, ...] = ("Rf", "Rr")
DESIGN_UNITS: dict[str, str] = {"Kf": "N/m", "Kr": "N/m", "Cf": "N s/m", "Cr": "N s/m",
                                "Rf": "-", "Rr": "-"}
#: Length of the spring and damper part of the design vector ``p`` (the model's own).
N_DESIGN = len(DESIGN_NAMES)


def design_names(design: Any) -> tuple[str, ...]:
    """The variables of a design (a dict, a vector ``p`` or its length): ``Kf, Kr, Cf,
    Cr``, then ``Rf, Rr`` where the rebound ratios are design variables, in ``p``'s
    order."""
    if isinstance(design, Mapping):
        return tuple(k for k in (*DESIGN_NAMES, *RATIO_NAMES) if k in design)
    n = design if isinstance(design, int) else len(design)
    if n not in (N_DESIGN, N_DESIGN + len(RATIO_NAMES)):
        raise ValueError(f"a design has {N_DESIGN} or {N_DESIGN + len(RATIO_NAMES)} "
                         f"entries, got {n}")
    return (*DESIGN_NAMES, *RATIO_NAMES)[:n]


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
    kind : {"rms", "dose", "time", "peak", "floor", "design", "ratio"}
        ``rms``: ``sqrt(1/T integral c dt)`` of the single term ``c`` (an RK4 quadrature);
        ``dose``: ``(integral c dt)^(1/4)`` (the vibration dose value, ``c = a_w^4``);
        ``time``: ``integral c dt`` of an indicator ``c`` (the airborne time);
        ``peak``: ``max |s|`` over every sample of every term ``s``; ``floor``: ``min s``
        over them; ``design``: a function of the design alone (no simulation);
        ``ratio``: the quotient of the two metrics ``of`` (reported, not optimised).
    terms : Terms, optional
        The integrand (``rms``) or the signals (``peak``, ``floor``).
    continuous : bool
        A peak of a signal continuous in time (a position): its node values need no
        one-sided pair.
    objective : bool
        Whether the metric may be minimised (it is a "smaller is better" quantity).
    label : str
        Short name for axis labels ("body acceleration RMS").
    comfort : bool
        Reads the ISO 2631-1 filters' outputs: the model must carry seats.
    at_seat : bool
        Has a variant ``<name>@<seat>`` at each seat (its terms read the seat's outputs
        in place of ``zdd`` and ``a_wz``); a comfort metric without ``@`` is at the first
        seat.
    of : tuple of str
        A ``ratio``'s numerator and denominator metrics.
    wheels : bool
        Needs the tyre model's wheels (a wheel-hop mode).
    stiff : bool
        Falls as the springs and dampers stiffen (suspension travel): a sweep's anchor
        that minimises it starts at the bounds' stiff corner
        (:func:`~halfcar_opt.study.pareto.anchor_start`), where its minimum lies or near.
    """

    unit: str
    description: str
    kind: str
    terms: Terms | None = None
    continuous: bool = False
    objective: bool = True
    label: str = ""
    comfort: bool = False
    at_seat: bool = False
    of: tuple[str, str] = ("", "")
    wheels: bool = False
    stiff: bool = False

    def axis(self, name: str) -> str:
        """An axis label with name and unit: ``body acceleration RMS a_rms [m/s^2]``."""
        return f"{self.label or self.description} {name} [{self.unit}]"


def _load(y: Mapping[str, Any], W: tuple[float, float]) -> list:
    """Total tyre load of each axle (N): static plus dynamic."""
    return [W[0] + y["T_f"], W[1] + y["T_r"]]


#: Every metric the package computes, by its result-file name; a new metric is one entry.
METRICS: dict[str, MetricInfo] = {
    "a_rms": MetricInfo("m/s^2", "RMS body heave acceleration at the CG (comfort)", "rms",
                        lambda y, W: [y["zdd"] ** 2], label="body acceleration RMS",
                        at_seat=True),
    "l_rms": MetricInfo("-", "RMS dynamic tyre load / static load, mean of axles (handling)",
                        "rms", lambda y, W: [((y["T_f"] / W[0]) ** 2
                                              + (y["T_r"] / W[1]) ** 2) / 2],
                        label="dyn. tyre load RMS / static"),
    "d_max": MetricInfo("m", "peak suspension deflection, both axles", "peak",
                        lambda y, W: [y["d_f"], y["d_r"]], continuous=True,
                        label="peak suspension deflection", stiff=True),
    "rms_thetadd": MetricInfo("rad/s^2", "RMS body pitch acceleration", "rms",
                              lambda y, W: [y["thetadd"] ** 2], label="pitch acceleration RMS"),
    "rms_defl": MetricInfo("m", "RMS suspension deflection, mean of axles", "rms",
                           lambda y, W: [(y["d_f"] ** 2 + y["d_r"] ** 2) / 2],
                           label="suspension deflection RMS", stiff=True),
    "peak_zdd": MetricInfo("m/s^2", "peak |body heave acceleration|", "peak",
                           lambda y, W: [y["zdd"]], label="peak body acceleration",
                           at_seat=True),
    "peak_thetadd": MetricInfo("rad/s^2", "peak |body pitch acceleration|", "peak",
                               lambda y, W: [y["thetadd"]], label="peak pitch acceleration"),
    "min_tyre_load": MetricInfo("N", "smallest total tyre load of an axle (< 0: lift-off)",
                                "floor", _load, objective=False,
                                label="smallest axle tyre load"),
    "t_air": MetricInfo("s", "airborne time, summed over both axles (time with no tyre "
                        "load at the front plus at the rear; unilateral tyre)", "time",
                        lambda y, W: [y["air_f"] + y["air_r"]], label="airborne time"),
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
    # ride rules (docs/model.md, "Modes"): each end's own frequency, Olley's ratio, the
    # modes' damping ratios (of the model linearised about rest)
    "f_ride_f": MetricInfo("Hz", "front ride frequency: the front end's body frequency on "
                           "its own axle, sqrt(2 K_ride,f / m_f) / (2 pi), m_f = m Lr / L",
                           "design", label="front ride frequency"),
    "f_ride_r": MetricInfo("Hz", "rear ride frequency: the rear end's body frequency on its "
                           "own axle, sqrt(2 K_ride,r / m_r) / (2 pi), m_r = m Lf / L",
                           "design", label="rear ride frequency"),
    "olley_ratio": MetricInfo("-", "Olley's flat-ride ratio f_ride_f / f_ride_r (flat "
                              "ride: the front below the rear, about 0.8-0.9)", "design",
                              label="Olley ratio"),
    "zeta_bounce": MetricInfo("-", "damping ratio of the body bounce mode (ride "
                              "engineers' range 0.2-0.5)", "design",
                              label="bounce damping ratio"),
    "zeta_pitch": MetricInfo("-", "damping ratio of the body pitch mode", "design",
                             label="pitch damping ratio"),
    "zeta_hop_f": MetricInfo("-", "damping ratio of the front wheel-hop mode (tyre model)",
                             "design", label="front wheel-hop damping ratio", wheels=True),
    "zeta_hop_r": MetricInfo("-", "damping ratio of the rear wheel-hop mode (tyre model)",
                             "design", label="rear wheel-hop damping ratio", wheels=True),
    # ISO 2631-1 comfort (docs/model.md): the filters' outputs, at the first seat
    "a_wz": MetricInfo("m/s^2", "Wk-weighted RMS vertical acceleration at the seat "
                       "(ISO 2631-1)", "rms", lambda y, W: [y["a_wz"] ** 2],
                       label="Wk-weighted acceleration RMS", comfort=True, at_seat=True),
    "a_wtheta": MetricInfo("rad/s^2", "We-weighted RMS pitch acceleration (ISO 2631-1)",
                           "rms", lambda y, W: [y["a_wtheta"] ** 2],
                           label="We-weighted pitch acceleration RMS", comfort=True),
    "vdv": MetricInfo("m/s^1.75", "vibration dose value of the Wk-weighted vertical "
                      "acceleration at the seat, (int a_w^4 dt)^(1/4) (ISO 2631-1)", "dose",
                      lambda y, W: [y["a_wz"] ** 4], label="vibration dose value",
                      comfort=True, at_seat=True),
    "peak_awz": MetricInfo("m/s^2", "peak |Wk-weighted vertical acceleration| at the seat",
                           "peak", lambda y, W: [y["a_wz"]], continuous=True,
                           label="peak Wk-weighted acceleration", comfort=True,
                           at_seat=True),
    "crest": MetricInfo("-", "crest factor peak_awz / a_wz at the seat (ISO 2631-1: above "
                        "9 the RMS understates shocks; judge by the VDV)", "ratio",
                        objective=False, label="crest factor", comfort=True, at_seat=True,
                        of=("peak_awz", "a_wz")),
}


class _SeatView(Mapping):
    """The outputs ``y`` as a metric at seat ``seat`` reads them: ``zdd`` is the seat's
    vertical acceleration ``a_z@seat`` and ``a_wz`` its weighted one ``a_wz@seat``."""

    _AT: ClassVar[dict[str, str]] = {"zdd": "a_z", "a_wz": "a_wz"}

    def __init__(self, y: Mapping[str, Any], seat: str) -> None:
        self._y, self._seat = y, seat

    def __getitem__(self, key: str) -> Any:
        if key in self._AT:
            return self._y[f"{self._AT[key]}@{self._seat}"]
        return self._y[key]

    def __iter__(self):
        return iter(self._y)

    def __len__(self) -> int:
        return len(self._y)


def metric_info(name: str, first_seat: str | None = None) -> MetricInfo:
    """The registry entry of a metric name, seat variants ``<metric>@<seat>`` included.

    Parameters
    ----------
    name : str
        ``a_wz``, ``vdv@rear``, ``a_rms@driver``, ...
    first_seat : str, optional
        The seat a comfort metric without ``@`` is at: its terms then read that seat's
        outputs (``None``: the entry as registered, for its unit and labels).

    Raises
    ------
    KeyError
        An unknown metric, or ``@`` on a metric without seat variants.
    """
    base, at, seat = name.partition("@")
    info = METRICS[base]
    if at and not (info.at_seat and seat):
        raise KeyError(name)
    if not at and info.comfort and info.at_seat and first_seat is not None:
        seat = first_seat
    if not seat:
        return info
    terms = info.terms

    def seated(y: Mapping[str, Any], W: tuple[float, float]) -> list:
        return terms(_SeatView(y, seat), W)

    desc = info.description.replace(" at the CG", "").replace(" at the seat", "")
    return replace(info, terms=None if terms is None else seated,
                   of=tuple(f"{k}@{seat}" for k in info.of) if info.kind == "ratio" and at
                   else info.of, description=f"{desc}, at seat {seat}" if at else
                   info.description, comfort=info.comfort or bool(at),
                   label=f"{info.label} ({seat})" if at else info.label)


def seat_metric_names(seats: tuple[str, ...]) -> tuple[str, ...]:
    """Every metric a model with these seats offers beyond the registry's plain names:
    the comfort metrics at the first seat carry no suffix (docs/model.md), the others
    ``<metric>@<seat>``; ``a_rms`` and ``peak_zdd`` at the CG, so every seat has them
    with its suffix."""
    out = []
    for i, s in enumerate(seats):
        for k, info in METRICS.items():
            if info.at_seat and (i > 0 or not info.comfort):
                out.append(f"{k}@{s}")
    return tuple(out)


def of_kind(kind: str) -> tuple[str, ...]:
    """The metrics of one kind, in registry order."""
    return tuple(k for k, m in METRICS.items() if m.kind == kind)


#: The metrics that need the comfort filters (a model with seats).
COMFORT_METRICS: tuple[str, ...] = tuple(k for k, v in METRICS.items() if v.comfort)

#: The three metrics of docs/model.md's default objective, in order.
DEFAULT_OBJECTIVES: tuple[str, ...] = ("a_rms", "l_rms", "d_max")


def is_metric(name: str) -> bool:
    """Whether ``name`` is a metric (seat variants included)."""
    try:
        metric_info(name)
    except KeyError:
        return False
    return True
