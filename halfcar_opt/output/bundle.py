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

from halfcar_opt._version import __version__
from halfcar_opt.config.config import Config, config_to_dict
from halfcar_opt.config.schema import ConfigError
from halfcar_opt.numerics.compiled import report as kernel_report


def provenance(cfg: Config) -> dict[str, Any]:
    """Package and library versions, the time, the resolved config, and what the
    simulators ran on (compiled or interpreted kernels, :mod:`~halfcar_opt.numerics.compiled`)."""
    return {"package": "halfcar-opt", "version": __version__, "casadi": ca.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "config": config_to_dict(cfg),
            "kernels": kernel_report()}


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


#: The file that marks a folder as a bundle this tool wrote, and lists what it wrote.
MANIFEST = "manifest.json"
TOOL = "halfcar-opt"


class DestinationError(ConfigError):
    """The output folder cannot be used: it is not ours, not writable, or inside a bundle."""

    def __init__(self, reason: str) -> None:
        super().__init__("--out", reason)


def _listing(folder: Path) -> set[str]:
    """Every file and folder below ``folder``, as POSIX paths relative to it."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


def read_manifest(folder: Path) -> dict | None:
    """The manifest of a bundle of ours, or ``None`` if ``folder`` is not one."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ok = isinstance(data, dict) and data.get("tool") == TOOL and isinstance(data.get("files"),
                                                                           list)
    return data if ok else None


def check_destination(dest: Path) -> Path:
    """Refuse a bundle folder that this tool may not replace; return it resolved.

    A bundle may be written where nothing is, over an empty folder, or over a bundle of
    ours (its ``manifest.json``) that holds nothing but what the manifest lists. Anything
    else (a file, a folder of the user's, a bundle with a file added to it, the working
    folder, a folder inside another bundle) is refused, so no file of the user's is ever
    replaced or deleted.

    Raises
    ------
    DestinationError
        With the reason, before any work is done.
    """
    dest = Path(dest).expanduser().resolve()
    cwd = Path.cwd().resolve()
    if dest == cwd or dest in cwd.parents:
        raise DestinationError(f"{dest} is the working folder or holds it; name a folder "
                               "inside it")
    for up in dest.parents:
        if read_manifest(up) is not None:
            raise DestinationError(f"{dest} is inside the bundle {up}; bundles do not nest")
    if dest.is_symlink() or (dest.exists() and not dest.is_dir()):
        raise DestinationError(f"{dest} exists and is not a folder; it is left alone")
    if dest.is_dir():
        have = _listing(dest)
        if have:
            man = read_manifest(dest)
            if man is None:
                raise DestinationError(f"{dest} is not empty and is not a halfcar-opt bundle "
                                       f"(no {MANIFEST}); it is left alone")
            foreign = sorted(have - set(man["files"]) - {MANIFEST})
            if foreign:
                raise DestinationError(f"the bundle {dest} holds {foreign[0]!r}, which "
                                       "halfcar-opt did not write; it is left alone")
    # the nearest folder that exists must take the bundle (nothing is created yet: a run
    # refused later for bad input leaves no empty folders behind)
    base = dest.parent
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise DestinationError(f"cannot write in {dest.parent}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise DestinationError(f"cannot write in {base}: permission denied")
    return dest


def _write_manifest(folder: Path, meta: dict[str, Any]) -> None:
    files = sorted(_listing(folder))
    plain = {k: v for k, v in meta.items() if not isinstance(v, dict | list)}  # no config
    write_json(folder / MANIFEST, {"tool": TOOL, **plain, "files": files})


@contextmanager
def bundle(dest: Path, meta: dict[str, Any] | None = None) -> Iterator[Path]:
    """Yield a temporary folder to fill; on success it replaces ``dest`` whole.

    ``dest`` is checked first (:func:`check_destination`). The filled folder gets a
    ``manifest.json`` (``meta`` plus the list of its files) and is swapped into place
    with two renames, so ``dest`` is at every moment either the old bundle or the new one.
    On any exception the temporary folder is removed and ``dest`` is left as it was.
    """
    dest = check_destination(dest)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{dest.name}-", dir=dest.parent))
    except OSError as exc:
        raise DestinationError(f"cannot write in {dest.parent}: {exc.strerror}") from None
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; a bundle is an ordinary folder
    try:
        yield tmp
        _write_manifest(tmp, meta or {})
        check_destination(dest)  # still ours (nobody wrote into it while we computed)?
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = dest.parent / f".old-{dest.name}-{os.getpid()}"
    if dest.exists():
        os.replace(dest, old)
    os.replace(tmp, dest)  # the swap: dest is either the old or the new bundle
    shutil.rmtree(old, ignore_errors=True)  # checked above: only files we wrote


def write_bundle(dest: Path, fill: Callable[[Path], None],
                 meta: dict[str, Any] | None = None) -> Path:
    """Run ``fill(folder)`` inside :func:`bundle` and return the (resolved) ``dest``."""
    with bundle(dest, meta) as tmp:
        fill(tmp)
    return Path(dest).resolve()
