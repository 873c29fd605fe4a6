"""Result bundles: JSON, CSV and YAML files written all-or-nothing.

A bundle is a folder. It is written into a temporary sibling folder and swapped into
place only when complete, so an existing bundle is replaced as a whole or not at all.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import yaml

from . import __version__
from .config import Config, config_to_dict


def provenance(cfg: Config) -> dict[str, Any]:
    """Package and library versions, the time, and the resolved config."""
    return {"package": "halfcar-opt", "version": __version__, "casadi": ca.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "config": config_to_dict(cfg)}


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None  # JSON has no inf/nan
    return obj


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON (numpy values made plain, inf/nan as null)."""
    path.write_text(json.dumps(_plain(data), indent=2) + "\n", encoding="utf-8")


def write_yaml(path: Path, data: Any, header: str = "") -> None:
    """Write plain data as YAML, with an optional comment header."""
    text = yaml.safe_dump(_plain(data), sort_keys=False)
    path.write_text((header + "\n" if header else "") + text, encoding="utf-8")


def write_timeseries(path: Path, cols: dict[str, tuple[str, np.ndarray]]) -> None:
    """Write columns ``{name: (unit, values)}`` as CSV with headers ``name [unit]``."""
    names = list(cols)
    data = np.column_stack([cols[n][1] for n in names])
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([f"{n} [{cols[n][0]}]" for n in names])
        w.writerows([[f"{v:.9g}" for v in row] for row in data])


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """Read a ``timeseries.csv`` back as ``{name: values}`` (units stripped)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    names = [h.split(" [")[0] for h in rows[0]]
    data = np.array(rows[1:], dtype=float)
    return {n: data[:, i] for i, n in enumerate(names)}


def write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write a list of flat dicts as CSV, headers from the first row's keys."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows([_plain(r) for r in rows])


@contextmanager
def bundle(dest: Path) -> Iterator[Path]:
    """Yield a temporary folder to fill; on success it replaces ``dest`` whole.

    On any exception the temporary folder is removed and ``dest`` is left as it was.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{dest.name}-", dir=dest.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; a bundle is an ordinary folder
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = dest.parent / f".old-{dest.name}-{os.getpid()}"
    if dest.exists():
        os.replace(dest, old)
    os.replace(tmp, dest)  # the swap: dest is either the old or the new bundle
    shutil.rmtree(old, ignore_errors=True)


def write_bundle(dest: Path, fill: Callable[[Path], None]) -> Path:
    """Run ``fill(folder)`` inside :func:`bundle` and return ``dest``."""
    with bundle(dest) as tmp:
        fill(tmp)
    return dest
