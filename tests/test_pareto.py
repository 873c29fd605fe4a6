"""Pareto sweeps: front mathematics against brute force and hand values; the Avalon
sweep's points against their definitions; parallel, Dask and resumed runs against serial."""

import concurrent.futures as cf
import csv
import itertools
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict

from halfcar_opt.cli import main
from halfcar_opt.config.config import ConfigError, config_from_dict, config_to_dict, load_config
from halfcar_opt.study.journal import Journal, Progress
from halfcar_opt.study.pareto import (
    AUGMENT,
    PointSpec,
    anchor_specs,
    anchor_start,
    hypervolume,
    knee,
    non_dominated,
    sweep_specs,
)
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study
from halfcar_opt.study.sweep import PointSolver, _drive, _nearest_anchor, run_sweep

RNG = np.random.default_rng(7)


# ----------------------------------------------------------------------------- mathematics
def brute_force_front(F):
    n = len(F)
    return np.array([not any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i])
                             for j in range(n) if j != i) for i in range(n)])


@pytest.mark.parametrize("m", [2, 3])
def test_non_dominated_filter_matches_brute_force(m):
    for _ in range(30):
        F = RNG.integers(0, 6, size=(25, m)).astype(float)  # ties and duplicates on purpose
        np.testing.assert_array_equal(non_dominated(F), brute_force_front(F))


def test_hypervolume_hand_values():
    assert hypervolume(np.array([[1, 3], [2, 2], [3, 1]]), np.array([4, 4])) == 6.0
    assert hypervolume(np.array([[1, 1, 1]]), np.array([2, 2, 2])) == 1.0
    # two boxes of volume 4 and 2 overlapping in a unit cube
    assert hypervolume(np.array([[0, 0, 1], [1, 1, 0]]), np.array([2, 2, 2])) == 5.0
    # points beyond the reference add nothing
    assert hypervolume(np.array([[5, 0], [1, 3]]), np.array([4, 4])) == 3.0


def inclusion_exclusion(F, ref):
    """Exact volume of the union of the boxes [f_i, ref]."""
    total = 0.0
    for r in range(1, len(F) + 1):
        for S in itertools.combinations(range(len(F)), r):
            lo = F[list(S)].max(axis=0)
            total += (-1) ** (r + 1) * np.prod(np.clip(ref - lo, 0, None))
    return total


@pytest.mark.parametrize("m", [2, 3])
def test_hypervolume_matches_inclusion_exclusion(m):
    for _ in range(20):
        F = RNG.random((6, m))
        ref = np.full(m, 1.1)
        assert hypervolume(F, ref) == pytest.approx(inclusion_exclusion(F, ref), rel=1e-12)


def test_knee_is_the_point_nearest_utopia_after_scaling():
    F = np.array([[0.0, 10.0], [0.3, 3.0], [1.0, 0.0]])
    assert knee(F, np.array([0.0, 0.0]), np.array([1.0, 10.0])) == 1


def test_pareto_config_errors():
    d = config_dict("avalon_paper")
    d["pareto"] = {"objectives": ["a_rms"]}
    with pytest.raises(ConfigError, match=r"pareto\.objectives: need 2 or 3"):
        config_from_dict(d)
    d["pareto"] = {"objectives": ["a_rms", "min_tyre_load"]}
    with pytest.raises(ConfigError, match=r"pareto\.objectives: unknown 'min_tyre_load'"):
        config_from_dict(d)
    d["pareto"] = {"method": "nsga"}
    with pytest.raises(ConfigError, match=r"pareto\.method: unknown 'nsga'"):
        config_from_dict(d)


# ----------------------------------------------------------------------------- Avalon sweeps
def sweep_config(objectives, method="epsilon", points=6, name="sweep", dt=0.02):
    d = config_dict("avalon_paper")
    # the NLP and simulator share the grid at any step; 20 ms is what dt: auto chooses
    d["scenario"]["dt"] = dt
    d["name"] = name
    d["pareto"] = {"objectives": list(objectives), "method": method, "points": points}
    return config_from_dict(d)


@pytest.fixture(scope="module")
def eps2(tmp_path_factory):
    cfg = sweep_config(("a_rms", "d_max"))
    return cfg, run_sweep(PointSolver(Study(cfg)), tmp_path_factory.mktemp("j") / "j.jsonl",
                          quiet=True)


def F_of(recs, objectives):
    return np.array([[r["metrics"][k] for k in objectives] for r in recs])


def test_epsilon_front_points_succeed_meet_limits_and_do_not_dominate(eps2):
    cfg, res = eps2
    obj = cfg.pareto.objectives
    assert len(res.records) == 2 + cfg.pareto.points
    assert all(r["success"] for r in res.records), [r["status"] for r in res.records]
    assert np.all(non_dominated(F_of(res.records, obj)))
    for r in res.records:
        for k, eps in r["limits"].items():
            assert r["metrics"][k] <= eps * (1 + 1e-7), (r["id"], k)
        # the config's own limits, to the same solver tolerance
        assert r["metrics"]["d_max"] <= 0.10 * (1 + 1e-7)
        assert r["metrics"]["static_defl_f"] <= 0.15 * (1 + 1e-7)
    # the epsilon levels lie strictly between the anchors, so the front spans them
    F = F_of(res.records, obj)
    assert F[:, 0].min() == pytest.approx(res.utopia["a_rms"])
    assert F[:, 1].min() == pytest.approx(res.utopia["d_max"])


def test_three_objective_epsilon_rows_are_feasible_distinct_and_meet_their_limits(tmp_path):
    cfg = sweep_config(("a_rms", "d_max", "l_rms"), points=6)
    res = run_sweep(PointSolver(Study(cfg)), tmp_path / "e3.jsonl", quiet=True)
    obj = cfg.pareto.objectives
    assert all(r["success"] for r in res.records), [r["status"] for r in res.records]
    for r in res.records:
        for k, eps in r["limits"].items():
            assert r["metrics"][k] <= eps * (1 + 1e-7), (r["id"], k)
    # an inner point of a row binds its l_rms level or, where the row's ends coincide
    # (a_rms and l_rms do not conflict there), its d_max level moved towards the next row
    inner = [r for r in res.records if r["id"][-2:].isdigit()]
    assert inner
    for r in inner:
        assert any(r["metrics"][k] == pytest.approx(v, rel=1e-6) for k, v in r["limits"].items())
    F = F_of(res.records, obj)
    # so the inner points add distinct designs to the front
    Fi = F_of(inner, obj)
    ends = F_of([r for r in res.records if not r["id"][-2:].isdigit()], obj)
    gap = np.min(np.abs(Fi[:, None, :] - ends[None, :, :]).max(axis=2), axis=1)
    assert np.all(gap > 1e-6 * F.max(axis=0).max())
    assert np.all(non_dominated(F, 1e-9 * (F.max(axis=0) - F.min(axis=0))))


def test_anchors_are_lexicographic_minima(eps2):
    """Each anchor's first stage is its objective's own minimum, as a separate solve finds
    it; its second stage holds that objective within ``scenario.tol`` of the minimum and
    minimises the others there, as a separate solve with that limit finds it."""
    cfg, res = eps2
    st = Study(cfg)
    obj, rtol = cfg.pareto.objectives, cfg.scenario.tol
    norm = st.baseline().metrics
    for o in obj:
        rec = next(r for r in res.records if r["id"] == f"anchor-{o}")
        first = rec["first_stage"]
        sol = st.optimize(weights={k: (1.0 if k == o else AUGMENT) for k in obj})
        assert sol.success
        np.testing.assert_allclose(design_vector(first["design"]), design_vector(sol.design),
                                   rtol=1e-5)
        # the augmentation is too small to move the first stage off the plain minimum
        plain = st.optimize(weights={o: 1.0})
        v = first["metrics"][o]
        assert v == pytest.approx(plain.metrics[o], rel=1e-4)
        # the second stage: within the band, and no worse in the others
        assert rec["limits"] == {o: pytest.approx(v * (1 + rtol), rel=1e-12)}
        assert rec["metrics"][o] <= v * (1 + rtol) * (1 + 1e-7)
        assert (sum(rec["metrics"][k] / norm[k] for k in obj if k != o)
                <= sum(first["metrics"][k] / norm[k] for k in obj if k != o) * (1 + 1e-9))
        lex = st.optimize(weights={k: (AUGMENT if k == o else 1.0) for k in obj},
                          limits={o: (None, v * (1 + rtol))}, start=first["design"])
        assert lex.success
        np.testing.assert_allclose(design_vector(rec["design"]), design_vector(lex.design),
                                   rtol=1e-5)


def test_a_travel_anchor_starts_at_the_stiff_corner_and_the_others_at_the_vehicle():
    """The suspension-travel metrics fall as the car stiffens: their anchors start with
    every free spring and damper at its upper bound (a free rebound ratio and any fixed
    variable stay the vehicle's); every other anchor starts from the vehicle's design."""
    design = {"Kf": 36400.0, "Kr": 27300.0, "Cf": 3250.0, "Cr": 2600.0, "Rf": 2.5, "Rr": 2.5}
    bounds = {"Kf": (15e3, 80e3), "Cf": (500.0, 8000.0), "Cr": (400.0, 7000.0),
              "Rf": (1.0, 4.0)}
    specs = {s.id: s for s in anchor_specs(("a_rms", "d_max", "l_rms", "rms_defl"))}
    assert anchor_start(specs["anchor-d_max"], design, bounds) == {
        **design, "Kf": 80e3, "Cf": 8000.0, "Cr": 7000.0}
    assert anchor_start(specs["anchor-rms_defl"], design, bounds)["Kr"] == 27300.0
    assert anchor_start(specs["anchor-a_rms"], design, bounds) is None
    assert anchor_start(specs["anchor-l_rms"], design, bounds) is None


def drive_starts(tmp_path, fail=(), journalled=()):
    """The warm start each point of a little plan got from ``_drive``: chain 0 (a, a2),
    chain 1 (b, started from a) and chain 2 (c, started from b); ``fail`` fail, and
    ``journalled`` were finished before (a resumed sweep)."""
    specs = [PointSpec("a", "epsilon", {}, chain=0), PointSpec("a2", "epsilon", {}, chain=0),
             PointSpec("b", "epsilon", {}, chain=1, start="a"),
             PointSpec("c", "epsilon", {}, chain=2, start="b")]
    journal = Journal(tmp_path / "j.jsonl", "key", resume=False)
    for i in journalled:
        journal.add({"id": i, "success": True, "design": {"from": f"{i} (journal)"}})
    got = {}

    def submit(spec, norm, warm):
        got[spec.id] = warm
        ok = spec.id not in fail
        fut = cf.Future()
        fut.set_result(({"id": spec.id, "success": ok, "design": {"from": spec.id}},
                        f"{spec.id} solution" if ok else None))
        return fut

    _drive(submit, specs, {}, {0: "head 0", 1: "head 1", 2: "head 2"}, journal,
           Progress(quiet=True), "points")
    journal.close()
    return got


def test_a_row_starts_from_the_solution_of_the_row_below(tmp_path):
    """A chain whose first point names a ``start`` waits for that point and starts from
    its solution; from its own head where that point failed; resumed, from the design
    the journal holds; and the 3-objective plan starts every middle row from the row
    below (the bottom and top rows from their anchors)."""
    assert drive_starts(tmp_path / "1") == {"a": "head 0", "a2": "a solution",
                                             "b": "a solution", "c": "b solution"}
    assert drive_starts(tmp_path / "2", fail=("a",)) == {
        "a": "head 0", "a2": {"from": "a"}, "b": "head 1", "c": "b solution"}
    assert drive_starts(tmp_path / "3", journalled=("a",)) == {
        "a2": {"from": "a (journal)"}, "b": {"from": "a (journal)"}, "c": "b solution"}
    obj = ("a_rms", "d_max", "l_rms")
    specs = sweep_specs("epsilon", obj, 25, dict.fromkeys(obj, 0.0), dict.fromkeys(obj, 1.0))
    starts = {s.id: s.start for s in specs if s.start is not None}
    assert starts == {"eps-01-lo": "eps-00-lo", "eps-02-lo": "eps-01-lo",
                      "eps-03-lo": "eps-02-lo"}


def test_a_chain_starts_from_the_nearest_anchor_that_meets_its_limits():
    """From an anchor that breaks a point's limit IPOPT's warm start falls into its
    restoration phase; the nearest one that meets the limit is the start, and the nearest
    of all only where none does."""
    obj = ("a_rms", "d_max", "l_rms")
    anchors = [{"id": f"anchor-{o}", "metrics": dict(zip(obj, m, strict=True))}
               for o, m in (("a_rms", (0.74, 0.0822, 0.098)), ("d_max", (1.37, 0.0551, 0.186)),
                            ("l_rms", (0.75, 0.0827, 0.096)))]
    span = {"a_rms": 0.63, "d_max": 0.0276, "l_rms": 0.09}
    w = {"a_rms": AUGMENT, "d_max": AUGMENT, "l_rms": 1.0}
    row = PointSpec("eps-02-lo", "epsilon", w, {"d_max": 0.0689}, chain=2)
    assert _nearest_anchor(row, anchors, obj, span)["id"] == "anchor-d_max"
    high = PointSpec("eps-04-lo", "epsilon", w, {"d_max": 0.0824}, chain=4)
    assert _nearest_anchor(high, anchors, obj, span)["id"] == "anchor-a_rms"
    none = PointSpec("x", "epsilon", w, {"a_rms": 0.5}, chain=5)
    assert _nearest_anchor(none, anchors, obj, span)["id"] == "anchor-a_rms"


def test_weighted_sum_points_are_best_in_their_own_objective(tmp_path):
    cfg = sweep_config(("a_rms", "l_rms", "d_max"), method="weighted_sum", points=3)
    res = run_sweep(PointSolver(Study(cfg)), tmp_path / "ws.jsonl", quiet=True)
    obj = cfg.pareto.objectives
    assert all(r["success"] for r in res.records)
    span = np.array([res.nadir[k] - res.utopia[k] for k in obj])
    F = F_of(res.records, obj)
    assert np.all(non_dominated(F))
    for r in res.records:
        if r["kind"] != "weighted_sum":
            continue
        w = np.array([r["weights"][k] for k in obj])
        own = w @ (np.array([r["metrics"][k] for k in obj]) / span)
        assert np.all(own <= (F / span) @ w + 1e-7), r["id"]


def assert_same_records(a, b, rtol=1e-6):
    ra = {r["id"]: r for r in a}
    rb = {r["id"]: r for r in b}
    assert ra.keys() == rb.keys()
    for k in ra:
        assert ra[k]["status"] == rb[k]["status"], k
        np.testing.assert_allclose(design_vector(ra[k]["design"]), design_vector(rb[k]["design"]),
                                   rtol=rtol, err_msg=k)


def test_two_worker_processes_give_the_serial_front(eps2, tmp_path):
    cfg, serial = eps2
    par = run_sweep(PointSolver(Study(cfg)), tmp_path / "j.jsonl", workers=2, quiet=True)
    assert_same_records(serial.records, par.records)


def test_dask_local_cluster_gives_the_serial_front(eps2, tmp_path):
    cfg, serial = eps2
    res = run_sweep(PointSolver(Study(cfg)), tmp_path / "j.jsonl", workers=2, dask="local",
                    quiet=True)
    assert_same_records(serial.records, res.records)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_killed_sweep_resumes_to_the_same_pareto_csv(tmp_path):
    # on a 5 ms step a point takes long enough for the kill to land in mid-sweep
    cfg = sweep_config(("a_rms", "d_max"), dt=0.005)
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(cfg)))
    cmd = [sys.executable, "-m", "halfcar_opt.cli", "pareto", str(path), "--workers", "1",
           "--quiet"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run([*cmd, "--out", str(full)], check=True)
    journal = tmp_path / "cut.journal.jsonl"  # beside the bundle, visible
    proc = subprocess.Popen([*cmd, "--out", str(cut)])
    deadline = time.time() + 120
    while time.time() < deadline:  # kill once half the points are journalled
        if journal.exists() and len(journal.read_text().splitlines()) >= 1 + 4:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not cut.exists() and journal.exists()
    done = len(journal.read_text().splitlines()) - 1
    assert 4 <= done < 2 + cfg.pareto.points
    subprocess.run([*cmd, "--out", str(cut), "--resume"], check=True)
    a, b = read_csv(full / "pareto.csv"), read_csv(cut / "pareto.csv")
    assert [r["id"] for r in a] == [r["id"] for r in b]  # none lost, none duplicated
    for ra, rb in zip(a, b, strict=True):
        assert ra["status"] == rb["status"] and ra["on_front"] == rb["on_front"]
        for k in ("Kf", "Kr", "Cf", "Cr", "a_rms", "l_rms", "d_max"):
            assert float(rb[k]) == pytest.approx(float(ra[k]), rel=1e-6), (ra["id"], k)
    ids = [json.loads(x)["id"] for x in (cut / "pareto_points.jsonl").read_text().splitlines()[1:]]
    assert sorted(ids) == sorted({*ids}) and len(ids) == 2 + cfg.pareto.points
    assert not journal.exists()


def test_resuming_from_another_sweeps_journal_is_refused(tmp_path, capsys):
    from halfcar_opt.cli import main

    cfg = sweep_config(("a_rms", "d_max"), points=2, name="other")
    path = tmp_path / "other.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(cfg)))
    (tmp_path / "out.journal.jsonl").write_text('{"tool": "halfcar-opt", "sweep": "0123"}\n')
    rc = main(["pareto", str(path), "--out", str(tmp_path / "out"), "--resume", "--quiet",
               "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "journal of another sweep" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_file_at_the_journals_place_that_is_not_a_journal_is_left_alone(tmp_path, capsys):
    from halfcar_opt.cli import main

    cfg = sweep_config(("a_rms", "d_max"), points=2, name="mine")
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(cfg)))
    theirs = tmp_path / "out.journal.jsonl"
    theirs.write_text("my own notes\n")
    rc = main(["pareto", str(path), "--out", str(tmp_path / "out"), "--quiet", "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "is not a halfcar-opt sweep journal" in err
    assert theirs.read_text() == "my own notes\n"


def test_a_point_called_infeasible_is_re_solved_from_a_feasible_one(tmp_path):
    # sldemo's default 3-D sweep: six points between a row's ends were reported
    # Infeasible_Problem_Detected from their warm starts (which break their d_max limit),
    # though the row's lo end meets their limits; the polish pass must re-solve them
    from halfcar_opt.api import with_default_sweep

    cfg = with_default_sweep(load_config(CONFIGS / "sldemo.yaml"))
    res = run_sweep(PointSolver(Study(cfg)), tmp_path / "j.jsonl", workers=1, quiet=True)
    assert all(r["success"] for r in res.records), [(r["id"], r["status"]) for r in
                                                     res.records if not r["success"]]
    for r in res.records:  # and each meets its own limits, by the forward simulation
        for k, eps in r["limits"].items():
            assert r["metrics"][k] <= eps * (1 + 1e-7), (r["id"], k)


def test_a_load_case_sweep_gives_one_front_whatever_the_worker_count(tmp_path):
    # the CLI's pareto command once swept only the top-level scenario in one process
    # (SI units) and the load-case aggregates in worker processes: two different fronts
    d = config_dict("avalon_paper")  # dt: auto, 20 ms on this rigid car
    d["name"] = "two_speeds"
    d["scenarios"] = [{"name": "slow", "road": {"speed": 10 / 3.6}},
                      {"name": "fast", "road": {"speed": 20 / 3.6}}]
    d["pareto"] = {"objectives": ["a_rms", "d_max"], "points": 4}
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump(d))
    fronts = {}
    for w in (1, 2):
        out = tmp_path / f"w{w}"
        assert main(["pareto", str(path), "--out", str(out), "--quiet", "--workers", str(w)]) == 0
        fronts[w] = json.loads((out / "pareto.json").read_text())
    one_, two = fronts[1], fronts[2]
    assert one_["metrics_are"].startswith("relative") and two["metrics_are"] == one_["metrics_are"]
    np.testing.assert_allclose(one_["front"]["F"], two["front"]["F"], rtol=1e-6)
    np.testing.assert_allclose(one_["front"]["X"], two["front"]["X"], rtol=1e-6)
    assert one_["baseline"]["F"] == pytest.approx([1.0, 1.0])  # aggregates: the vehicle is 1
    # the sweep's report: the front's table lists each design of the front, the knee marked
    page = (tmp_path / "w1" / "report.html").read_text()
    table = page[page.index('id="front-table"'):page.index("</table>", page.index(
        'id="front-table"'))]
    assert table.count("<tr") == 1 + len(one_["front"]["ids"])
    assert all(f"<td>{i}" in table for i in one_["front"]["ids"])
    assert "(knee)" in table


@pytest.mark.parametrize("method", ["epsilon", "weighted_sum"])
@pytest.mark.parametrize(("points", "lengths"), [(8, [4, 4]), (7, [4, 3]), (5, [5]),
                                                 (12, [4, 4, 4]), (25, [5] * 5)])
def test_a_two_objective_sweeps_chains_are_as_long_as_each_other(method, points, lengths):
    # the fewest chains of at most 5, of lengths within one point of each other (the
    # ride study's 8 points: 4 + 4, where 5 + 3 left a worker waiting for the longer),
    # each in the order of its limits (epsilon: loosening, so each start meets the next
    # point's limit) and every level exactly once
    specs = sweep_specs(method, ("a_wz", "l_rms"), points, {"a_wz": 0.4, "l_rms": 0.1},
                        {"a_wz": 0.8, "l_rms": 0.3})
    chains = [[s for s in specs if s.chain == c] for c in sorted({s.chain for s in specs})]
    assert [len(c) for c in chains] == lengths
    key = ((lambda s: s.limits["l_rms"]) if method == "epsilon"
           else (lambda s: s.weights["a_wz"]))
    flat = [key(s) for c in chains for s in c]
    assert flat == sorted(flat) and len(set(flat)) == points


class _Journal:
    """The records a polish reads and adds to (a journal without its file)."""

    def __init__(self, records):
        self.records = {r["id"]: r for r in records}

    def add(self, rec):
        self.records[rec["id"]] = rec


def _rec(pid, d_max, a_rms, limit):
    return {"id": pid, "success": True, "limits": {"d_max": limit}, "design": {"Kf": a_rms},
            "metrics": {"d_max": d_max, "a_rms": a_rms}}


@pytest.mark.parametrize(("other_a_rms", "own_excess", "tried"), [
    (0.99995, 5e-5, False),  # better by less than tol: noise, not a better start
    (0.999, 5e-5, True),     # better by more than tol: re-solved from it
    (1.001, 2e-4, True),     # over its own limit by more than tol: re-solved, as failed
])
def test_the_polish_judges_points_to_the_metrics_accuracy(other_a_rms, own_excess, tried):
    # the records hold the forward simulator's metrics, which meet an active limit of the
    # NLP only to the accuracy control's tol (1e-4): a point 5e-5 over its own limit is
    # feasible for it, and a start must beat it by more than tol to be tried (judged to
    # 1e-9, every point on an active limit was re-solved in vain)
    from halfcar_opt.study.sweep import PointSpec, _polish

    spec = PointSpec("p", "epsilon", {"a_rms": 1.0}, {"d_max": 0.05}, 0)
    journal = _Journal([_rec("p", 0.05 * (1 + own_excess), 1.0, 0.05),
                        _rec("q", 0.05, other_a_rms, 0.05)])
    calls = []

    class Done:
        def result(self):
            return {**journal.records["p"], "metrics": {"d_max": 0.05, "a_rms": 1.0}}, None

    def submit(s, norm, warm):
        calls.append((s.id, warm))
        return Done()

    _polish(submit, [spec], {"a_rms": 1.0, "d_max": 1.0}, journal, True, 1e-4)
    assert calls == ([("p", {"Kf": other_a_rms})] if tried else [])
