"""What a ride engineer reads off a design besides its time histories, as data: the
frequency responses of the car linearised about rest, its springs (wheel and ride rates,
static deflections) and its dampers as a supplier quotes them (force at standard
speeds). The figures, the CSVs and the report are drawn from these."""

from __future__ import annotations

import numpy as np

from halfcar_opt.model.metrics import ride_rate
from halfcar_opt.model.parts import Parts, damper_law
from halfcar_opt.numerics.frequency import BAND, frequency_response, linearise, road_input
from halfcar_opt.study.scenario import Scenario, design_vector

#: Spacing of the frequency responses over :data:`~halfcar_opt.numerics.frequency.BAND`:
#: at most 1 % of the frequency (a wheel hop of damping ratio 0.1 spans 20 points) and a
#: tenth of the wheelbase filter's period ``1 / tau`` (its notches resolved).
REL_STEP, DELAY_STEP = 0.01, 0.1


def frequencies(tau: float) -> np.ndarray:
    """The frequencies (Hz) of the responses for a wheelbase delay ``tau`` (s)."""
    f = [BAND[0]]
    while f[-1] < BAND[1]:
        f.append(f[-1] + min(REL_STEP * f[-1], DELAY_STEP / tau))
    return np.minimum(np.array(f), BAND[1])
#: The suspension speeds of the damper table (m/s): the industry's test speeds.
DAMPER_SPEEDS = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)


def frequency_data(sc: Scenario, design: dict[str, float]) -> dict:
    """The magnitude of each response per unit road displacement under the front wheel
    (the rear's a wheelbase later at the scenario's speed), at :func:`frequencies`.

    Returns
    -------
    dict
        ``f`` (Hz), ``responses`` ``{name: (unit, |H|)}``: ``zdd`` and each seat's
        ``a_z@<seat>`` (and Wk-weighted ``a_wz@<seat>``) body acceleration per m
        (1/s^2), ``thetadd`` pitch acceleration (rad/s^2/m), ``T_f/W_f``, ``T_r/W_r`` the
        dynamic tyre load over the static per m (1/m), ``d_f``, ``d_r`` the suspension
        travel per m (-); ``tau`` the wheelbase delay (s), ``speed`` (m/s),
        ``linearised`` (the car has parts that are linear only about rest).
    """
    p = design_vector(design)
    m = sc.model
    lin = linearise(m, p)
    L, speed = m.vehicle.Lf + m.vehicle.Lr, sc.cfg.road.speed
    f = frequencies(L / speed)
    U = road_input(f, speed, L, m.parts.contact_length)
    Y = frequency_response(lin, U, f)
    W = m.static_tyre_load
    resp: dict[str, tuple[str, np.ndarray]] = {}
    for name in m.output_names:
        if name == "zdd" or name.startswith(("a_z@", "a_wz@")):
            resp[name] = ("1/s^2", np.abs(Y[name]))
    resp["thetadd"] = ("rad/s^2/m", np.abs(Y["thetadd"]))
    resp["T_f/W_f"] = ("1/m", np.abs(Y["T_f"]) / W[0])
    resp["T_r/W_r"] = ("1/m", np.abs(Y["T_r"]) / W[1])
    resp["d_f"] = ("-", np.abs(Y["d_f"]))
    resp["d_r"] = ("-", np.abs(Y["d_r"]))
    return {"f": f, "responses": resp, "tau": L / speed, "speed": speed,
            "linearised": not m.parts.linear, "contact_length": m.parts.contact_length}


def spring_rows(sc: Scenario, design: dict[str, float]) -> list[dict]:
    """``springs.csv`` rows of one design: per axle the wheel rate (per corner), the
    tyre's rate and the ride rate (the two in series), the sprung load and the static
    deflection of the spring."""
    v, m = sc.model.vehicle, sc.model
    rows = []
    for j, (axle, key) in enumerate((("front", "Kf"), ("rear", "Kr"))):
        K = design[key]
        W = m.sprung_weight[j]
        rows.append({"axle": axle, "wheel_rate_N_per_m": K,
                     "tyre_rate_N_per_m": v.kt if m.kind == "tyre" else "",
                     "ride_rate_N_per_m": ride_rate(K, v.kt, m),
                     "sprung_load_N": W / 2, "static_deflection_m": W / (2 * K)})
    return rows


def damper_rows(parts: Parts, design: dict[str, float], label: str) -> list[dict]:
    """``dampers.csv`` rows of one design: per axle and direction the force of one
    damper (and of the axle's two) at :data:`DAMPER_SPEEDS`, by the exact law (knee
    and blow-off included)."""
    rows = []
    for j, (axle, key, rk) in enumerate((("front", "Cf", "Rf"), ("rear", "Cr", "Rr"))):
        rho = design.get(rk, parts.rho[j])
        for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
            for vs in DAMPER_SPEEDS:
                F = float(damper_law(design[key], sign * vs, rho, parts.knee[j],
                                     parts.blowoff[j]))
                rows.append({"design": label, "axle": axle, "direction": direction,
                             "speed_m_per_s": vs, "force_per_damper_N": abs(F),
                             "force_per_axle_N": 2 * abs(F)})
    return rows


#: Ride engineers' rules of thumb for a passenger car, ``(metric, lo, hi, rule)``:
#: body frequencies of 1-1.5 Hz and damping ratios of 0.2-0.5 (Gillespie, Fundamentals of
#: Vehicle Dynamics, SAE 1992, ch. 5), and Olley's flat ride, the front's frequency below
#: the rear's at about 0.8-0.9 of it (Milliken & Milliken, Chassis Design, SAE 2002).
RIDE_RULES: tuple[tuple[str, float, float, str], ...] = (
    ("f_ride_f", 1.0, 1.5, "body frequency 1-1.5 Hz"),
    ("f_ride_r", 1.0, 1.5, "body frequency 1-1.5 Hz"),
    ("zeta_bounce", 0.2, 0.5, "damping ratio 0.2-0.5"),
    ("zeta_pitch", 0.2, 0.5, "damping ratio 0.2-0.5"),
    ("olley_ratio", 0.8, 0.9, "Olley's flat ride: front 0.8-0.9 of the rear"),
)


def ride_rules(metrics: dict[str, float]) -> list[dict]:
    """Each rule of :data:`RIDE_RULES` judged on a design's metrics: ``{metric, value,
    min, max, rule, met}``."""
    return [{"metric": k, "value": float(metrics[k]), "min": lo, "max": hi, "rule": rule,
             "met": bool(lo <= metrics[k] <= hi)}
            for k, lo, hi, rule in RIDE_RULES if k in metrics]
