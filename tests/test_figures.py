"""Figures an engineer reads without the code: units, limits, static levels, legends,
and which study and design they show."""

import itertools

import numpy as np
import pytest
from conftest import CONFIGS

import halfcar_opt as hc
import halfcar_opt.cli
from halfcar_opt.output import plots, result_plots
from halfcar_opt.output.study_bundle import write_runs


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


@pytest.fixture(scope="module")
def avalon():
    sim = hc.simulate(CONFIGS / "avalon_paper.yaml")
    return sim, sim.columns


def test_wheel_forces_show_total_axle_load_static_level_and_lift_off(avalon):
    sim, cols = avalon
    static = sim.only.info["static_tyre_load"]
    fig = plots.wheel_forces({"baseline": cols}, static, "title")
    for ax, side, W in zip(fig.axes, ("f", "r"), static, strict=True):
        legend = _legend(ax)
        assert any(t.startswith("static load") for t in legend)
        assert "lift-off (load 0)" in legend
        line = ax.get_lines()[0]
        # the curve is the total load of the axle's two tyres, in kN
        np.testing.assert_allclose(line.get_ydata(), (W + cols[f"T_{side}"][1]) * 1e-3)
        assert "axle load [kN]" in ax.get_ylabel()
    # the study's headline is visible: the tyres leave the road (total load below 0)
    assert min(ax.get_lines()[0].get_ydata().min() for ax in fig.axes) < 0
    assert sim.metrics["min_tyre_load"] < 0


def test_a_limit_far_off_a_small_response_is_named_not_drawn():
    sim = hc.simulate(CONFIGS / "sldemo.yaml")  # ~10 mm deflection against a 100 mm limit
    cols = sim.columns
    fig = plots.deflections({"baseline": cols}, 0.10)
    for ax in fig.axes:
        assert "limit d_max <= 100 mm (off scale)" in _legend(ax)
        lo, hi = ax.get_ylim()
        assert hi < 30 and lo > -30  # mm: the response fills the axes
    fig = plots.deflections({"baseline": cols}, 0.012)  # a limit near the response: drawn
    assert "limit d_max <= 12 mm" in _legend(fig.axes[0])


def test_single_design_figures_name_the_study_and_design(tmp_path):
    # the titles the bundle writer gives its figures, not one this test builds
    cfg = hc.load_config(CONFIGS / "sldemo.yaml")
    jobs = []
    write_runs(tmp_path, {"baseline": hc.simulate(cfg)}, False, cfg, {}, 1, jobs)
    assert jobs
    for fn, args, path in jobs:
        fig = fn(*args)
        assert "sldemo" in fig.get_suptitle() and "Kf 28000 N/m" in fig.get_suptitle(), path


def test_pareto_figures_label_axes_with_names_and_units():
    F = np.array([[1.0, 0.10, 0.3], [1.2, 0.09, 0.2], [1.5, 0.08, 0.25]])
    names = ("a_rms", "d_max", "l_rms")
    fig = result_plots.pareto_pair(F, F, names, 0, 1, np.array([1.4, 0.095, 0.3]), 1)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "body acceleration RMS a_rms [m/s^2]"
    assert ax.get_ylabel() == "peak suspension deflection d_max [m]"
    assert "colour: l_rms" in ax.get_title()  # why the baseline may seem to beat the front
    assert fig.axes[1].get_ylabel().endswith("l_rms [-]")  # the colour bar
    assert "solved, not on the front" not in _legend(ax)  # nothing hidden under the front
    more = np.vstack([F, [[1.6, 0.1, 0.4]]])
    assert "solved, not on the front" in _legend(result_plots.pareto_pair(
        more, F, names, 0, 1, F[0], 1).axes[0])
    par = result_plots.pareto_parallel(F, names, F[0], 1)
    assert len(par.axes[0].get_xticklabels()) == 3
    X = np.array([[15e3, 15e3, 500, 900], [2e4, 15e3, 700, 800], [3e4, 15e3, 900, 700]])
    box = {k: (15e3, 8e4) if k[0] == "K" else (500, 8e3) for k in ("Kf", "Kr", "Cf", "Cr")}
    des = result_plots.pareto_designs(X, F, "a_rms", 1, box, floors={"Kr": 15e3})
    # one legend for the four panels: the bound in view (Kf's lower), the springs' floor
    assert len(des.legends) == 1 and all(ax.get_legend() is None for ax in des.axes)
    assert {"design bound", "static-deflection limit", "knee"} <= {
        t.get_text() for t in des.legends[0].get_texts()}
    # an off-scale bound is not drawn: Cf runs 500-900, its upper bound 8000 is not in view
    cf = des.axes[2]
    assert all(max(line.get_ydata()) < 1000 for line in cf.get_lines())


def test_dense_lines_are_decimated_without_losing_a_peak():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 40_006)
    y = np.sin(37 * t) * np.exp(-t) + 0.01 * rng.standard_normal(len(t))
    td, yd = plots.decimate(t, y)
    assert len(td) <= plots.MAX_POINTS + 2 and np.all(np.diff(td) > 0)
    assert yd.max() == y.max() and yd.min() == y.min()  # the extremes are kept exactly
    assert set(zip(td, yd, strict=True)) <= set(zip(t, y, strict=True))  # no new points
    short = np.arange(10.0)
    assert plots.decimate(short, short)[0] is short  # a short line is drawn as it is
    # every bucket keeps its first minimum and first maximum, as argmin and argmax find
    # them bucket by bucket (ties on purpose: a rounded signal; and with a NaN)
    for yy in (y, np.round(y, 1), np.where(t > 9.0, np.nan, y)):
        edges = np.linspace(0, len(t), plots.MAX_POINTS // 2 + 1).astype(int)
        keep = [0, len(t) - 1]
        for a, b in itertools.pairwise(edges):
            keep += [a + int(np.argmin(yy[a:b])), a + int(np.argmax(yy[a:b]))]
        np.testing.assert_array_equal(plots.decimate(t, yy)[0], t[np.unique(keep)])
