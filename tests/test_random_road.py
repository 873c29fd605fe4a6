"""ISO 8608 random roads: the realisation's spectrum is the standard's, it starts flat and
smooth, and bad random-road keys name their path."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import one
from scipy.signal import welch

from halfcar_opt.config.config import ISO8608_CLASSES, ConfigError, config_from_dict
from halfcar_opt.model.metrics import modal_analysis
from halfcar_opt.model.road import iso8608_psd, make_profile, road_input
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study
from tests.test_loadcases import BASE

ROAD = {"kind": "iso8608", "iso_class": "C", "speed": 20.0}


def cfg_with(road=None, **scenario):
    d = copy.deepcopy(BASE)
    d["road"] = {**ROAD, **(road or {})}
    d["scenario"] = {"T": 4.0, **scenario}
    return config_from_dict(d)


def test_classes_are_the_standards_geometric_means():
    # ISO 8608: class A's Gd(n0) is 16e-6 m^3 (n0 = 0.1 cycles/m), each class 4x the last
    assert ISO8608_CLASSES["A"] == pytest.approx(16e-6)
    assert ISO8608_CLASSES["C"] == pytest.approx(256e-6)
    assert ISO8608_CLASSES["H"] == pytest.approx(16e-6 * 4**7)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_realised_psd_is_iso8608s_by_welch(seed):
    r = cfg_with({"seed": seed}).road
    prof = make_profile(r)
    period = r.components / (r.band[1] - r.band[0])  # 1 / (the sinusoids' spacing)
    ds = 0.05  # m: 10 samples per shortest wavelength (0.35 m)
    s = np.arange(0.0, period, ds)
    h, _ = prof.realisation(s)
    # over 1/dn the cross terms of the sinusoids average out exactly, so the variance is
    # sum A^2 / 2 up to each term's own cos(4 pi n s) residue (< 1 % with the longest
    # wave 1/0.011 m in a 355 m record), and sum A^2 / 2 is the integral of Gd over the
    # band by the midpoint rule (w = 2: Gd0 n0^2 (1/lo - 1/hi) in closed form)
    lo, hi = r.band
    exact = ISO8608_CLASSES["C"] * 0.1**2 * (1 / lo - 1 / hi)
    assert np.var(h) == pytest.approx(np.sum(prof.amplitude**2) / 2, rel=1e-2)
    dn = (hi - lo) / r.components
    midpoint = dn**2 / (12 * lo**2)  # the midpoint rule's error on n^-2 (0.55 % here)
    assert np.sum(prof.amplitude**2) / 2 == pytest.approx(exact * (1 - midpoint), rel=1e-3)
    # Welch (51 m segments): in every octave from 0.08 to 2.56 cycles/m the power is the
    # formula's within 20 % (each octave's estimate from ~13 segments scatters ~5-10 %)
    f, P = welch(h, fs=1 / ds, nperseg=1024)
    f, P = f[1:], P[1:]
    G = iso8608_psd(f, ISO8608_CLASSES["C"], 2.0)
    for a in 0.08 * 2.0 ** np.arange(5):
        m = (f >= a) & (f < 2 * a)
        assert P[m].sum() / G[m].sum() == pytest.approx(1.0, abs=0.2), a


def test_road_fades_in_from_flat_with_its_slope_and_rear_follows_a_wheelbase_later():
    cfg = cfg_with(road={"fade": 10.0})
    prof = make_profile(cfg.road)
    eps = 1e-9
    h, dh = prof(np.array([-1.0, 0.0, eps, cfg.road.fade - eps, cfg.road.fade]))
    assert h[0] == 0 and h[1] == 0 and abs(dh[1]) < 1e-12  # flat start, no kink
    assert h[3] == pytest.approx(h[4], abs=1e-9) and dh[3] == pytest.approx(dh[4], rel=1e-6)
    road = road_input(cfg)
    t = np.linspace(1.0, 3.0, 7)
    u = road.evaluate(t)
    lag = cfg.wheelbase / cfg.road.speed
    assert u[2] == pytest.approx(road.evaluate(t - lag)[0], abs=1e-12)


def test_auto_step_resolves_the_roads_highest_frequency():
    st = Study(cfg_with())
    f_max = 20.0 * make_profile(st.cfg.road).n_max  # the highest sinusoid, just below 2.83
    # 8 steps a period, and not finer than the tol needs: that bound itself is tried first
    assert one(st).dt == pytest.approx(1 / (8 * f_max), rel=1e-12)
    assert Study(cfg_with(dt=0.01)).warnings[-1].startswith("scenario.dt: 0.01 s does not "
                                                               "resolve the road")


@pytest.mark.parametrize(("road", "path"), [
    ({"iso_class": None}, "road.iso_class"),
    ({"Gd0": 1e-4}, "road.iso_class"),
    ({"iso_class": "Z"}, "road.iso_class"),
    ({"band": [2.0, 1.0]}, "road.band"),
    ({"components": 10}, "road.components"),
    ({"height": 0.1}, "road.height"),
    ({"fade": -1.0}, "road.fade"),
])
def test_bad_random_road_keys_name_their_path(road, path):
    with pytest.raises(ConfigError) as err:
        cfg_with({k: v for k, v in road.items()})
    assert err.value.path == path


def test_the_default_fade_is_two_periods_of_the_slowest_body_mode():
    # the README's road: with the old fixed 10 m the tool warned against its own default
    st = Study(cfg_with(road={"iso_class": "B", "speed": 22.2, "seed": 0}))
    sc = one(st)
    f = min(m["f_Hz"] for m in modal_analysis(sc.model, design_vector(
        st.cfg.vehicle.design)).values() if m["f_Hz"] > 0)
    assert sc.cfg.road.fade == pytest.approx(2 * 22.2 / f, rel=1e-12)
    assert st.cfg.road.fade is None  # the user's config keeps its null
    assert not [w for w in st.warnings if w.startswith("road.fade")]
