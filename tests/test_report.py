"""``report.html``: written into every bundle from the bundle's files, parsed here: every
image resolves, the tables carry the bundle's numbers; ``halfcar-opt report`` rebuilds it
from the files alone and refuses a folder that is not ours. The frequency-response CSV,
the damper and spring tables are in the bundle."""

from __future__ import annotations

import csv
import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIGS

from halfcar_opt.cli import main
from halfcar_opt.output.report import _num


class _Page(HTMLParser):
    """The page's images, and the text of each table cell by table id."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.tables: dict[str, list[list[str]]] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        elif tag == "table":
            self._table = a.get("id", f"table{len(self.tables)}")
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self.tables[self._table].append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._table:
            self.tables[self._table][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "paper"
    assert main(["run", str(CONFIGS / "avalon_paper.yaml"), "--out", str(out),
                 "--quiet"]) == 0
    return out


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_the_report_links_every_figure_and_carries_the_bundles_numbers(bundle):
    page = _parse(bundle / "report.html")
    assert page.images and all((bundle / src).is_file() for src in page.images)
    pngs = {p.relative_to(bundle).as_posix() for p in bundle.rglob("*.png")}
    assert set(page.images) == pngs  # every figure of the bundle, once
    summary = json.loads((bundle / "summary.json").read_text())
    rows = {r[0]: r for r in page.tables["design-table"][1:]}
    for k, v in summary["optimum"]["design"].items():
        assert rows[k][3] == _num(v)
    assert rows["J"][3] == _num(summary["optimum"]["J"])
    assert rows["a_rms"][2] == _num(summary["baseline"]["metrics"]["a_rms"])
    assert "report.html" in json.loads((bundle / "manifest.json").read_text())["files"]


def test_report_rebuilds_the_page_from_the_files_alone(bundle, capsys):
    page = bundle / "report.html"
    before = page.read_text()
    page.unlink()
    assert main(["report", str(bundle)]) == 0
    assert page.read_text() == before
    assert main(["report", str(bundle.parent)]) == 2  # not a bundle: refused, one line
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a halfcar-opt bundle" in err[0]


def test_the_bundle_has_the_frequency_responses_and_the_tables(bundle):
    with open(bundle / "optimum" / "frequency_response.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:3] == ["f [Hz]", "|zdd| [1/s^2]", "|thetadd| [rad/s^2/m]"]
    f = [float(r[0]) for r in rows[1:]]
    assert f[0] == 0.3 and f[-1] == 30.0 and all(np.diff(f) > 0)
    with open(bundle / "dampers.csv", newline="") as fh:
        dampers = list(csv.DictReader(fh))
    assert {r["speed_m_per_s"] for r in dampers} == {"0.05", "0.1", "0.2", "0.3", "0.5", "1.0"}
    assert {(r["design"], r["axle"], r["direction"]) for r in dampers} == {
        (d, a, w) for d in ("baseline", "optimum") for a in ("front", "rear")
        for w in ("compression", "rebound")}
    with open(bundle / "springs.csv", newline="") as fh:
        springs = list(csv.DictReader(fh))
    summary = json.loads((bundle / "summary.json").read_text())
    opt_f = next(r for r in springs if r["design"] == "optimum" and r["axle"] == "front")
    assert float(opt_f["static_deflection_m"]) == pytest.approx(
        summary["optimum"]["metrics"]["static_defl_f"], rel=1e-12)
    for f in ("frequency_response.png", "modes.png"):
        assert (bundle / f).is_file()
