"""Write a resized copy of a study file: other grid values for some variables (a smoke size).

A study's size lives in its file; a test or a ``--quick`` run writes a copy with fewer values
instead of a second hand-kept file, so the copy differs from the study only where asked (and the
rig paths, made absolute so the copy may live anywhere). The copy is an ordinary study file: its
text and hash are the provenance of what ran.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wdopt.sweep.study import StudyError, load_study


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise StudyError(f"a study file cannot hold the number {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise StudyError(f"a study file cannot hold {type(v).__name__} {v!r}")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def _table(header: str, table: Mapping[str, Any]) -> list[str]:
    return [header, *(f"{_key(k)} = {_value(v)}" for k, v in table.items()), ""]


def resize_study(
    source: str | Path, dest: str | Path, values: Mapping[str, Sequence[float]]
) -> Path:
    """Write ``source`` to ``dest`` with the grid values of the named variables replaced.

    Args:
        source: a study file.
        dest: the copy to write (its folder is created).
        values: variable path (its first path, for linked ones) -> the new grid values.

    Returns:
        ``dest``, validated by :func:`wdopt.sweep.study.load_study`.

    Raises:
        StudyError: the source is malformed, a path is not one of its variables, or the copy is
            not a valid study.
    """
    src = Path(source)
    load_study(src)  # the source must be valid as it stands
    data = tomllib.loads(src.read_text())
    study = dict(data["study"])
    for key in ("rig", "rigs", "points"):
        if key in study:
            raw = study[key]
            study[key] = ([str((src.parent / r).resolve()) for r in raw] if isinstance(raw, list)
                          else str((src.parent / raw).resolve()))  # fmt: skip
    variables = [dict(v) for v in data["variable"]]
    first = [v["path"][0] if isinstance(v["path"], list) else v["path"] for v in variables]
    unknown = set(values) - set(first)
    if unknown:
        raise StudyError(f"{src}: no variable(s) {sorted(unknown)} to resize; known: {first}")
    for v, path in zip(variables, first, strict=True):
        if path in values:
            new = [float(x) if not float(x).is_integer() else int(x) for x in values[path]]
            for key in ("points", "lower", "upper"):
                v.pop(key, None)
            v["values"] = new
    lines = _table("[study]", study)
    for v in variables:
        lines += _table("[[variable]]", v)
    for o in data["output"]:
        lines += _table("[[output]]", o)
    if "sensitivity" in data:
        lines += _table("[sensitivity]", data["sensitivity"])
    out = Path(dest)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# {src.name} resized ({', '.join(sorted(values))})\n" + "\n".join(lines))
    load_study(out)
    return out


def run_sized(
    source: str | Path,
    out_dir: str | Path,
    values: Mapping[str, Sequence[float]] | None = None,
    *,
    progress: bool = True,
) -> Path:
    """Run a study (resized first when ``values`` are given) into ``out_dir``; return the folder.

    A folder already holding this study is resumed (a finished one is only re-finalised); one
    holding another version of it (an edited file, another size) is replaced.
    """
    import shutil

    from wdopt.sweep.runner import run_study
    from wdopt.sweep.store import RAW

    out = Path(out_dir)
    path = Path(source)
    if values:
        path = resize_study(path, out.with_name(out.name + ".study.toml"), values)
    study = load_study(path)
    raw = out / RAW
    if raw.is_dir():
        import zarr

        if zarr.open_group(str(raw), mode="r").attrs.get("study_hash") != study.text_hash:
            shutil.rmtree(out)
    run_study(study, out, resume=raw.is_dir(), progress=progress)
    return out
