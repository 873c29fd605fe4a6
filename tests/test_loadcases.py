"""Load cases: payload physics, one design over several scenarios, and the aggregates."""

from __future__ import annotations

import copy
import csv
import json

import numpy as np
import pytest
import yaml

from halfcar_opt import api, cli
from halfcar_opt.config.config import ConfigError, config_from_dict, laden
from halfcar_opt.model.metrics import objective_value
from halfcar_opt.model.vehicle import G
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

BASE = {
    "model": "rigid",
    "vehicle": {"mass": 1570.0, "Iyy": 2730.0, "Lf": 1.23, "Lr": 1.65, "Kf": 36400.0,
                "Kr": 27300.0, "Cf": 3250.0, "Cr": 2600.0},
    "road": {"kind": "circular_hump", "length": 0.9, "height": 0.1, "speed": 4.1667,
             "t_start": 1.0},
    "scenario": {"T": 4.0, "dt": 0.01},
    # the static deflections only: every scenario has the same feasible set of designs
    "optimize": {"constraints": {"d_max": None}},
}
FULL = [{"name": "rear", "mass": 150.0, "x": -0.6}, {"name": "boot", "mass": 40.0, "x": -2.4}]


def doc(scenarios=None, **top):
    d = copy.deepcopy(BASE)
    d.update(top)
    if scenarios is not None:
        d["scenarios"] = scenarios
    return d


def test_payload_moves_cg_inertia_and_static_loads_as_by_hand():
    cfg = config_from_dict(doc(payloads={"full": FULL}))
    v = laden(cfg.vehicle, cfg.payloads["full"])
    M = 1570 + 190
    xc = (150 * -0.6 + 40 * -2.4) / M  # ahead of the unladen CG
    assert v.mass == pytest.approx(M, rel=1e-15)
    assert v.Lf == pytest.approx(1.23 - xc, rel=1e-15)
    assert v.Lr == pytest.approx(1.65 + xc, rel=1e-15)
    # parallel axis: the body about the new CG, plus each point mass
    Iyy = 2730 + 1570 * xc**2 + 150 * (-0.6 - xc) ** 2 + 40 * (-2.4 - xc) ** 2
    assert v.Iyy == pytest.approx(Iyy, rel=1e-14)
    # static axle loads balance the weight and its moment about either axle
    Wf, Wr = M * G * v.Lr / 2.88, M * G * v.Lf / 2.88
    assert Wf + Wr == pytest.approx(1570 * G + 190 * G, rel=1e-14)
    W0f = 1570 * G * 1.65 / 2.88
    # about the front axle: a mass at x (ahead of the CG) sits Lf - x behind it
    moment = 150 * G * (1.23 + 0.6) + 40 * G * (1.23 + 2.4) + 1570 * G * 1.23
    assert Wr == pytest.approx(moment / 2.88, rel=1e-13)
    st = Study(config_from_dict(doc(
        [{"name": "empty"}, {"name": "full", "payload": "full"}], payloads={"full": FULL})))
    for name, (wf, wr) in {"empty": (W0f, 1570 * G * 1.23 / 2.88), "full": (Wf, Wr)}.items():
        m = st.scenarios[name].evaluate(st.cfg.vehicle.design).metrics
        assert m["static_defl_f"] == pytest.approx(wf / (2 * 36400.0), rel=1e-13)
        assert m["static_defl_r"] == pytest.approx(wr / (2 * 27300.0), rel=1e-13)
        sag_f, sag_r = (wf - W0f) / (2 * 36400.0), (wr - 1570 * G * 1.23 / 2.88) / (2 * 27300.0)
        assert m["sag_f"] == pytest.approx(sag_f, abs=1e-15)
        assert m["sag_r"] == pytest.approx(sag_r, abs=1e-15)
        assert m["sag_pitch"] == pytest.approx((sag_f - sag_r) / 2.88, abs=1e-15)


def test_scenarios_share_one_model_build():
    st = Study(config_from_dict(doc(
        [{"name": "empty"}, {"name": "full", "payload": "full"}], payloads={"full": FULL})))
    odes = {id(s.model.ode) for s in st.scenarios.values()}
    assert odes == {id(st.model.ode)}
    assert st.scenarios["full"].model.vehicle.mass == pytest.approx(1760.0)


def test_n_copies_of_one_scenario_give_the_single_scenario_optimum():
    single = Study(config_from_dict(doc()))
    ref = single.optimize()
    lc = Study(config_from_dict(doc([{"name": f"copy{i}"} for i in range(3)])))
    sol = lc.optimize()
    assert ref.success and sol.success
    assert sol.J == pytest.approx(ref.J, rel=1e-9)
    np.testing.assert_allclose(design_vector(sol.design), design_vector(ref.design), rtol=1e-7)


def _speeds(aggregate="weighted_sum"):
    return Study(config_from_dict(doc(
        [{"name": "slow", "road": {"speed": 2.7778}}, {"name": "fast", "road": {"speed": 6.9444}}],
        optimize={"constraints": {"d_max": None}, "aggregate": aggregate})))


def test_the_joint_optimum_beats_each_single_scenario_optimum_on_the_aggregate():
    lc = _speeds()
    joint = lc.optimize()
    assert joint.success
    J_joint = objective_value(lc.metrics(design_vector(joint.design)), lc.cfg.optimize.weights,
                              lc.baseline().metrics)
    assert J_joint == pytest.approx(joint.J, rel=1e-8)  # the NLP's J is the simulator's
    for name, sc in lc.scenarios.items():
        own = Study(sc.cfg).optimize()  # that load case alone, as a study of its own
        assert own.success
        J_own = objective_value(lc.metrics(design_vector(own.design)), lc.cfg.optimize.weights,
                                lc.baseline().metrics)
        assert J_joint <= J_own * (1 + 1e-9), name


def test_worst_case_is_no_worse_in_its_worst_scenario_than_the_weighted_sum():
    ws, wc = _speeds(), _speeds("worst_case")
    a, b = ws.optimize(), wc.optimize()
    assert a.success and b.success

    def worst(lc, design):
        per = lc.scenario_metrics(design_vector(design))
        return max(lc.scenario_J(per).values())

    assert worst(wc, b.design) <= worst(wc, a.design) * (1 + 1e-9)
    assert b.J == pytest.approx(worst(wc, b.design), rel=1e-8)
    assert sum(1 for s in b.active if s.startswith("tau")) == 0  # tau is no named limit


def test_per_scenario_constraint_binds_only_where_stated():
    lc = Study(config_from_dict(doc(
        [{"name": "empty"},
         {"name": "full", "payload": "full", "constraints": {"d_max": {"max": 0.085}}}],
        payloads={"full": FULL})))
    sol = lc.optimize()
    assert sol.success
    per = lc.scenario_metrics(design_vector(sol.design))
    assert per["full"]["d_max"] == pytest.approx(0.085, rel=1e-6)
    assert "full: d_max <= 0.085" in sol.active
    assert not any(s.startswith("empty: d_max") for s in sol.active)


@pytest.mark.parametrize(("change", "path"), [
    ({"scenarios": []}, "scenarios"),
    ({"scenarios": [{"name": "a", "payload": "nope"}]}, "scenarios[0].payload"),
    ({"scenarios": [{"name": "a"}, {"name": "a"}]}, "scenarios[1].name"),
    ({"scenarios": [{"name": "a", "road": {"speed": -1}}]}, "scenarios[0].road.speed"),
    ({"scenarios": [{"name": "a", "road": {"kind": "step", "speed": 3.0}}]},
     "scenarios[0].road.height"),
    ({"scenarios": [{"name": "a", "constraints": {"d_max": {"min": 0.01}}}]},
     "scenarios[0].constraints.d_max.min"),
    ({"scenarios": [{"name": "a", "weight": -1}]}, "scenarios[0].weight"),
    ({"scenarios": [{"name": "a", "colour": 1}]}, "scenarios[0].colour"),
    ({"payloads": {"p": [{"mass": 5000, "x": 2.7}]}}, "payloads.p"),
    ({"payloads": {"p": [{"mass": 0, "x": 1.0}]}}, "payloads.p[0].mass"),
    ({"optimize": {"aggregate": "median"}}, "optimize.aggregate"),
    ({"scenarios": [{"name": "a", "dt": "fast"}]}, "scenarios[0].dt"),
    ({"scenarios": [{"name": "a", "dt": 9.0}]}, "scenarios[0].dt"),
])
def test_bad_load_cases_name_their_key(change, path):
    with pytest.raises(ConfigError) as err:
        config_from_dict(doc(**change))
    assert err.value.path == path


def _two_cases(**top):
    return doc([{"name": "empty", "road": {"speed": 2.78}},
                {"name": "full", "payload": "full", "constraints": {"d_max": {"max": 0.09}}}],
               payloads={"full": FULL}, **top)


def test_run_writes_the_load_case_bundle(tmp_path):
    path = tmp_path / "lc.yaml"
    path.write_text(yaml.safe_dump(_two_cases(name="lc")))
    out = tmp_path / "out"
    assert cli.main([str(path), "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["result"] == "optimal" and set(s["scenarios"]) == {"empty", "full"}
    for name in ("empty", "full"):
        sc = s["scenarios"][name]
        assert {"baseline", "optimum", "accuracy", "limits"} <= set(sc)
        assert (out / name / "optimum" / "timeseries.csv").is_file()
        assert (out / name / "compare_deflections.png").is_file()
    assert s["scenarios"]["full"]["optimum"]["metrics"]["d_max"] <= 0.09 * (1 + 1e-7)
    assert s["baseline"]["J"] == pytest.approx(1.0)  # each metric over the vehicle's own
    assert s["sensitivity"]["parameters"] and (out / "sensitivity.png").is_file()
    rows = list(csv.DictReader((out / "scenarios.csv").open()))
    assert [(r["scenario"], r["design"]) for r in rows] == [
        ("empty", "baseline"), ("empty", "optimum"), ("full", "baseline"), ("full", "optimum")]
    assert float(rows[2]["mass_kg"]) == pytest.approx(1760.0)
    # the optimum's metrics in the table are the re-simulated ones of the summary
    assert float(rows[3]["d_max"]) == pytest.approx(s["scenarios"]["full"]["optimum"][
        "metrics"]["d_max"], rel=1e-12)


def test_pareto_over_load_cases_sweeps_the_aggregates():
    cfg = config_from_dict(_two_cases(pareto={"objectives": ["a_rms", "d_max"], "points": 3}))
    run = api.pareto(cfg)
    assert all(r["success"] for r in run.records)
    lc = Study(cfg)
    # the comfort anchor's first stage is the joint problem's optimum of the a_rms
    # aggregate alone; its second stage keeps a_rms within scenario.tol of it
    anchor = next(r for r in run.records if r["id"] == "anchor-a_rms")
    own = lc.optimize(weights={"a_rms": 1.0})
    a = anchor["first_stage"]["metrics"]["a_rms"]
    assert a == pytest.approx(own.metrics["a_rms"], rel=1e-7)
    assert a * (1 - 1e-7) <= anchor["metrics"]["a_rms"] <= a * (1 + cfg.scenario.tol) * (1 + 1e-7)
    # every front point's values are the aggregates of its design, re-simulated
    for x, f in zip(run.X, run.F, strict=True):
        m = lc.metrics(x)
        assert f == pytest.approx([m["a_rms"], m["d_max"]], rel=1e-9)
    assert np.all(np.diff(run.F[np.argsort(run.F[:, 0]), 1]) <= 1e-9)  # a front


def test_simulate_gives_each_load_case():
    sims = api.simulate(config_from_dict(_two_cases())).scenarios
    assert set(sims) == {"empty", "full"}
    assert sims["full"].metrics["sag_r"] > sims["full"].metrics["sag_f"] > 0  # rear-heavy load
    assert sims["empty"].metrics["sag_f"] == 0.0


def test_a_scenario_horizon_that_misses_its_event_names_the_scenario():
    d = _two_cases()
    d["scenarios"][0]["T"] = 1.5  # the rear axle leaves the hump at 2.36 s
    with pytest.raises(ConfigError) as err:
        Study(config_from_dict(d))
    assert err.value.path == "scenarios[0].T" and "2.36 s" in err.value.reason
