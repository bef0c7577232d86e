"""Reading fracture networks: the CSV format and inline segment lists.

CSV format (the one of the Salt Cove data)::

    # Domain bounding box
    0.0,-4000.0,1000.0,-3000.0        <- box row: xmin, ymin, xmax, ymax
    # Fracture segments
    x0,y0,x1,y1                       <- one segment per row

Lines starting with ``#`` (after optional blanks) and blank lines are ignored; text after a
``#`` on a data line is an inline comment. Every data row has exactly four finite numbers.

Named columns: a header line (not a comment) whose first four names are ``x0,y0,x1,y1`` may
name further per-segment columns, e.g. ``x0,y0,x1,y1,reference_aperture,friction``; every row
after it then has that many fields (an empty field means "not set": NaN). A box row, if any,
comes before the header. :func:`read_network_table` returns the columns;
:func:`read_network_csv` ignores them.
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["NetworkError", "read_network_csv", "read_network_table", "segments_array", "box_array"]

#: the names of the coordinate columns of a header line
COORDINATE_COLUMNS = ("x0", "y0", "x1", "y1")

_BOX_COMMENT = re.compile(r"\b(box|domain)\b", re.IGNORECASE)


class NetworkError(InputError):
    """A fracture network (file, segment list or cleaned network) is malformed."""


def _parse_row(text: str, path: str | os.PathLike, lineno: int) -> tuple[float, ...]:
    fields = [f.strip() for f in text.split(",")]
    if len(fields) != 4:
        raise NetworkError(
            f"{path}:{lineno}: expected 4 comma-separated numbers (x0,y0,x1,y1 or a box "
            f"xmin,ymin,xmax,ymax), got {len(fields)} field(s): {text!r}"
        )
    try:
        values = tuple(float(f) for f in fields)
    except ValueError:
        raise NetworkError(f"{path}:{lineno}: not a number in row {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise NetworkError(f"{path}:{lineno}: non-finite value in row {text!r}")
    return values


def read_network_csv(
    path: str | os.PathLike, *, has_box: bool | None = None
) -> tuple[np.ndarray | None, np.ndarray]:
    """Read a network CSV file; return ``(box, segments)``.

    ``box`` is ``(xmin, ymin, xmax, ymax)`` or ``None``; ``segments`` is ``(N, 4)``.
    ``has_box=True/False`` says whether the first data row is the box. With ``None``
    (default) it is the box if a comment line before it mentions "box" or "domain", or, when
    there is no comment at all before it, if it is a proper box (xmin < xmax, ymin < ymax)
    that contains every endpoint of the remaining rows. Named columns after a header line
    (module docstring) are read and dropped; see :func:`read_network_table`.
    Raises :class:`NetworkError` naming the file and line of a malformed row.
    """
    box, segments, _columns = read_network_table(path, has_box=has_box)
    return box, segments


def _header_names(text: str) -> list[str] | None:
    """The column names if ``text`` is a header line (starts with x0,y0,x1,y1), else None."""
    names = [f.strip() for f in text.split(",")]
    if len(names) >= 4 and tuple(n.lower() for n in names[:4]) == COORDINATE_COLUMNS:
        return names
    return None


def read_network_table(
    path: str | os.PathLike, *, has_box: bool | None = None
) -> tuple[np.ndarray | None, np.ndarray, dict[str, np.ndarray]]:
    """Read a network CSV file; return ``(box, segments, columns)``.

    ``columns`` maps each named column after ``x0,y0,x1,y1`` of a header line to an ``(N,)``
    float array (NaN where a field is empty); it is empty for the plain four-column format.
    With a header, the box is the single row before it, if any (``has_box`` as in
    :func:`read_network_csv` decides otherwise only without a header).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise NetworkError(f"{path}: cannot read network file ({err.strerror or err})") from None
    rows: list[tuple[float, ...]] = []
    linenos: list[int] = []
    box_comment = False
    any_comment_before_data = False
    names: list[str] | None = None
    header_line = 0
    before_header: list[tuple[float, ...]] = []
    extra: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            if not rows:
                any_comment_before_data = True
                box_comment = box_comment or bool(_BOX_COMMENT.search(stripped))
            continue
        data = stripped.split("#", 1)[0].strip()
        header = _header_names(data)
        if header is not None:
            if names is not None:
                raise NetworkError(f"{path}:{lineno}: second header line (first on line {header_line})")
            _check_names(header, path, lineno)
            names, header_line = header, lineno
            before_header, rows, linenos = rows, [], []
            continue
        if names is None:
            rows.append(_parse_row(data, path, lineno))
        else:
            values = _parse_named_row(data, names, path, lineno)
            rows.append(values[:4])
            extra.append(list(values[4:]))
        linenos.append(lineno)
    box = None
    if names is not None:
        if len(before_header) > 1:
            raise NetworkError(f"{path}:{header_line}: {len(before_header)} rows before the header line "
                               f"(only a box row xmin,ymin,xmax,ymax may precede it)")
        if before_header and has_box is not False:
            try:
                box = box_array(before_header[0])
            except NetworkError as err:
                raise NetworkError(f"{path}: row before the header: {err}") from None
        values = np.array(rows, dtype=float).reshape(-1, 4)
        table = np.array(extra, dtype=float).reshape(-1, len(names) - 4)
        columns = {name: table[:, k].copy() for k, name in enumerate(names[4:])}
        return box, values, columns
    values = np.array(rows, dtype=float).reshape(-1, 4)
    if has_box is None:
        if any_comment_before_data:
            has_box = box_comment
        else:
            has_box = _looks_like_box(values)
    if has_box:
        if len(values) == 0:
            raise NetworkError(f"{path}: no box row (file has no data rows)")
        try:
            box = box_array(values[0])
        except NetworkError as err:
            raise NetworkError(f"{path}:{linenos[0]}: {err}") from None
        values = values[1:]
    return box, values.copy(), {}


def _check_names(names: list[str], path: str | os.PathLike, lineno: int) -> None:
    seen: set[str] = set()
    for name in names[4:]:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise NetworkError(f"{path}:{lineno}: bad column name {name!r} in the header line")
        if name in seen or name.lower() in COORDINATE_COLUMNS:
            raise NetworkError(f"{path}:{lineno}: column {name!r} named twice in the header line")
        seen.add(name)


def _parse_named_row(text: str, names: list[str], path: str | os.PathLike, lineno: int) -> tuple[float, ...]:
    fields = [f.strip() for f in text.split(",")]
    if len(fields) != len(names):
        raise NetworkError(f"{path}:{lineno}: expected {len(names)} comma-separated fields "
                           f"({','.join(names)}), got {len(fields)}: {text!r}")
    out: list[float] = []
    for k, (name, f) in enumerate(zip(names, fields)):
        if not f and k >= 4:
            out.append(math.nan)  # not set for this segment
            continue
        try:
            v = float(f)
        except ValueError:
            raise NetworkError(f"{path}:{lineno}: column {name}: not a number {f!r}") from None
        if not math.isfinite(v):
            raise NetworkError(f"{path}:{lineno}: column {name}: non-finite value {f!r}")
        out.append(v)
    return tuple(out)


def _looks_like_box(values: np.ndarray) -> bool:
    if len(values) < 2:
        return False
    x0, y0, x1, y1 = values[0]
    if not (x0 < x1 and y0 < y1):
        return False
    pts = values[1:].reshape(-1, 2)
    return bool(np.all((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)))


def box_array(obj: Iterable[float] | np.ndarray) -> np.ndarray:
    """Validate a box ``(xmin, ymin, xmax, ymax)``; return it as a float array of shape (4,)."""
    try:
        box = np.asarray(obj, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise NetworkError(f"box must be 4 numbers (xmin, ymin, xmax, ymax), got {obj!r}") from None
    if box.shape != (4,):
        raise NetworkError(f"box must be 4 numbers (xmin, ymin, xmax, ymax), got {box.size}")
    if not np.all(np.isfinite(box)):
        raise NetworkError(f"box has a non-finite value: {box.tolist()}")
    if not (box[0] < box[2] and box[1] < box[3]):
        raise NetworkError(f"box needs xmin < xmax and ymin < ymax, got {box.tolist()}")
    return box


def segments_array(obj: object) -> np.ndarray:
    """Validate inline segments (``[[x0, y0, x1, y1], ...]`` or ``(N, 2, 2)``); return ``(N, 4)``.

    Raises :class:`NetworkError` naming the index of the first malformed segment.
    """
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "fiu":
        arr = obj.astype(float)
        if arr.size == 0:
            return np.zeros((0, 4))
        if arr.ndim == 3 and arr.shape[1:] == (2, 2):
            arr = arr.reshape(-1, 4)
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise NetworkError(f"segments must have shape (N, 4) or (N, 2, 2), got {obj.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        if bad.size:
            raise NetworkError(f"segment {bad[0]}: non-finite value {arr[bad[0]].tolist()}")
        return arr.copy()
    if isinstance(obj, (str, bytes)) or not isinstance(obj, Iterable):
        raise NetworkError(f"segments must be a list of [x0, y0, x1, y1], got {type(obj).__name__}")
    out: list[list[float]] = []
    for i, seg in enumerate(obj):
        try:
            vals = np.asarray(seg, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise NetworkError(f"segment {i}: expected 4 numbers [x0, y0, x1, y1], got {seg!r}") from None
        if vals.shape != (4,):
            raise NetworkError(f"segment {i}: expected 4 numbers [x0, y0, x1, y1], got {seg!r}")
        if not np.all(np.isfinite(vals)):
            raise NetworkError(f"segment {i}: non-finite value in {seg!r}")
        out.append(vals.tolist())
    return np.array(out, dtype=float).reshape(-1, 4)
