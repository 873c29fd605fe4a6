"""ISO 2631-1 comfort: the weightings against the standard, the seat metrics against an
independent realisation integrated adaptively, and the config's seats (the filters'
exact integration: tests/test_filters.py)."""

import numpy as np
import pytest
from conftest import config_dict, one
from reference import WK_CONSTANTS, Reference, iso_weighting

from halfcar_opt.config.config import ConfigError, config_from_dict, scenario_configs
from halfcar_opt.model.iso2631 import WD, WE, WK
from halfcar_opt.model.metrics import metric_set, metrics_from_samples
from halfcar_opt.numerics.integrate import Simulator
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

#: ISO 2631-1 Table 3, Wk (x 1000 in the standard), at the nominal one-third-octave
#: frequencies 0.5-80 Hz.
WK_TABLE = {0.5: 0.418, 0.63: 0.459, 0.8: 0.477, 1.0: 0.482, 1.25: 0.484, 1.6: 0.494,
            2.0: 0.531, 2.5: 0.631, 3.15: 0.804, 4.0: 0.967, 5.0: 1.039, 6.3: 1.054,
            8.0: 1.036, 10.0: 0.988, 12.5: 0.902, 16.0: 0.768, 20.0: 0.636, 25.0: 0.513,
            31.5: 0.405, 40.0: 0.314, 50.0: 0.246, 63.0: 0.186, 80.0: 0.132}
#: Wd of the same table, 0.5-8 Hz: the a-v transition and band limits of We's structure
#: with other constants.
WD_TABLE = {0.5: 0.853, 0.63: 0.944, 0.8: 0.992, 1.0: 1.011, 1.25: 1.008, 1.6: 0.968,
            2.0: 0.890, 2.5: 0.776, 3.15: 0.642, 4.0: 0.512, 5.0: 0.409, 6.3: 0.323,
            8.0: 0.253}
#: The table rounds to three digits (0.1 % at 0.5): 0.3 % also covers the standard's
#: computing its table at the nominal frequencies; ISO 8041 allows far more (+-1 dB).
TABLE_RTOL = 3e-3

SEATS = [{"name": "driver", "x": 0.35}, {"name": "rear", "x": -0.75}]


@pytest.mark.parametrize(("w", "table"), [(WK, WK_TABLE), (WD, WD_TABLE)])
def test_weighting_magnitudes_match_the_standards_table(w, table):
    f = np.array(list(table))
    assert np.abs(w.response(f)) == pytest.approx(np.array(list(table.values())),
                                                  rel=TABLE_RTOL)


def test_we_at_1_hz():
    assert abs(WE.response(1.0)[0]) == pytest.approx(0.880, rel=TABLE_RTOL)


@pytest.mark.parametrize("w", [WK, WE, WD])
def test_realisation_has_the_analogue_filters_phase(w):
    # the state space (cascade of scaled sections) against the standard's product of
    # transfer functions evaluated directly: magnitude and phase, to rounding
    f = np.logspace(-2, 3, 301)
    assert np.allclose(w.response(f), w.analogue(f), rtol=1e-10, atol=0)


def test_independent_realisation_agrees():
    # the reference simulator's tf2ss realisation is a different route to the same filter
    A, B, C, D = iso_weighting(**WK_CONSTANTS)
    f = np.logspace(-1, 2.5, 50)
    H = np.array([C @ np.linalg.solve(2j * np.pi * fi * np.eye(len(B)) - A, B) + D for fi in f])
    assert np.allclose(H, WK.analogue(f), rtol=1e-8)


def _seated(model="tyre", **extra):
    d = config_dict("avalon")
    d.pop("pareto")
    d["model"] = model
    if model == "rigid":  # no wheel to lift: the rigid model takes no contact law
        d["vehicle"].pop("contact")
    d["seats"] = SEATS
    d["scenario"]["dt"] = 0.001
    d.update(extra)
    return config_from_dict(d)


@pytest.mark.parametrize("model", ["rigid", "tyre"])
def test_seat_metrics_agree_with_adaptive_reference(model):
    # docs/model.md's seat kinematics and ISO 2631-1's filters, ours (cascade, RK4 on the
    # kink-aligned 1 ms grid) against the reference (tf2ss, DOP853 at 1e-11): the
    # quadratures to 1e-6, the sampled peaks to 1e-4 (their samples differ); issue 10
    # asks for 0.1 %
    cfg = _seated(model)
    p = design_vector(cfg.vehicle.design)
    study = Study(cfg)
    ours, ref = study.metrics(p), Reference(cfg).metrics(p)
    info = metric_set(study.model).info
    comfort = [k for k in ours if k in ref and ("@" in k or info[k].comfort)]
    assert {"a_wz", "vdv", "a_wtheta", "crest", "a_rms@rear", "vdv@rear"} <= set(comfort)
    for k in comfort:
        rel = 1e-4 if k.startswith(("peak", "crest")) else 1e-6
        assert ours[k] == pytest.approx(ref[k], rel=rel), k
    # a seat off the CG moves with the pitch too: its own value, not the CG's
    assert ours["a_rms@rear"] != pytest.approx(ours["a_rms"], rel=1e-2)


def test_a_payload_moves_the_seats_lever():
    # seats stay put on the body; a payload moves the CG, so the lever from the laden CG
    # is x - x_c. The load-case study's shared model (symbolic lever) against the
    # reference of the laden vehicle with the lever moved by hand
    d = config_dict("avalon")
    d.pop("pareto")
    d["seats"] = SEATS
    d["scenario"]["dt"] = 0.001
    d["payloads"] = {"boot": [{"mass": 150.0, "x": -2.2, "name": "luggage"}]}
    d["scenarios"] = [{"name": "laden", "payload": "boot"}]
    cfg = config_from_dict(d)
    (_, sub), = scenario_configs(cfg)
    xc = cfg.vehicle.Lf - sub.vehicle.Lf
    assert xc < 0 and sub.seats[0].x == pytest.approx(SEATS[0]["x"] - xc)
    p = design_vector(cfg.vehicle.design)
    ours = Study(cfg).scenario_metrics(p)["laden"]
    ref = Reference(sub).metrics(p)
    for k in ("a_rms@driver", "a_wz", "vdv@rear"):
        assert ours[k] == pytest.approx(ref[k], rel=1e-6), k


def test_no_seats_no_filters_and_a_comfort_metric_at_the_cg():
    plain = config_from_dict({**config_dict("avalon"), "pareto": None})
    assert Study(plain).model.nx == 8  # a study without comfort metrics pays nothing
    d = config_dict("avalon")
    d.pop("pareto")
    d["optimize"]["weights"] = {"a_wz": 1.0}
    st = Study(config_from_dict(d))
    assert st.model.seats == (("cg", 0.0),)
    m = st.metrics(design_vector(st.cfg.vehicle.design))
    assert m["a_rms@cg"] == pytest.approx(m["a_rms"], rel=1e-12)


@pytest.mark.parametrize(("change", "path"), [
    ({"seats": [{"name": "a", "x": 0.1}, {"name": "a", "x": 0.2}]}, "seats[1].name"),
    ({"seats": [{"name": "a b", "x": 0.1}]}, "seats[0].name"),
    ({"seats": [{"name": "roof", "x": 4.0}]}, "seats[0].x"),
    ({"seats": []}, "seats"),
    ({"seats": [{"name": "a"}]}, "seats[0].x"),
    ({"optimize": {"weights": {"vdv@nobody": 1.0}}}, "optimize.weights"),
    ({"optimize": {"constraints": {"crest": {"max": 9.0}}}}, "optimize.constraints.crest"),
    ({"optimize": {"constraints": {"vdv": {"min": 1.0}}}}, None),
])
def test_bad_seats_and_seat_metrics_are_refused_with_their_path(change, path):
    d = config_dict("avalon")
    d.pop("pareto")
    d["seats"] = SEATS
    for k, v in change.items():
        d[k] = v
    if path is None:  # a lower limit on a dose is legal (it is not a peak)
        config_from_dict(d)
        return
    with pytest.raises(ConfigError) as exc:
        config_from_dict(d)
    assert exc.value.path == path


def test_the_nlp_carries_only_the_filters_its_metrics_read():
    # each Wk filter is 8 states at every node: an NLP over the driver's VDV needs the
    # driver's filter alone, and its metrics are the full model's to rounding
    st = Study(_seated())
    assert st.model.nx == 8 + 2 * 8 + 6
    lean, sim = one(st).nlp_model(("vdv", "l_rms", "d_max", "a_rms@rear"))
    assert lean.nx == 8 + 8 and lean.filtered == ("driver",) and not lean.pitch_filter
    assert one(st).nlp_model(("a_rms", "d_max"))[0].nx == 8
    assert one(st).nlp_model(("a_wtheta",))[0].nx == 8 + 6
    p = design_vector(st.cfg.vehicle.design)
    tr = sim.run(p)
    lm = metrics_from_samples(metric_set(lean), tr.q, tr.s_samples, tr.design_values,
                              st.cfg.scenario.T)
    # the full model on the same grid at the lean one's smoothing width
    whole = Simulator(st.model.with_width(lean.delta), one(st).grid).run(p)
    full = metrics_from_samples(metric_set(st.model), whole.q, whole.s_samples,
                                whole.design_values, st.cfg.scenario.T)
    for k in ("vdv", "a_wz", "peak_awz", "crest", "a_rms@rear", "d_max", "l_rms"):
        assert lm[k] == pytest.approx(full[k], rel=1e-12), k
    assert "vdv@rear" not in lm
