"""Reading fracture networks: the CSV format and inline segment lists.

CSV format (the one of the Salt Cove data)::

    # Domain bounding box
    0.0,-4000.0,1000.0,-3000.0        <- box row: xmin, ymin, xmax, ymax
    # Fracture segments
    x0,y0,x1,y1                       <- one segment per row

Lines starting with ``#`` (after optional blanks) and blank lines are ignored; text after a
``#`` on a data line is an inline comment. Every data row has exactly four finite numbers.
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["NetworkError", "read_network_csv", "segments_array", "box_array"]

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
    that contains every endpoint of the remaining rows.
    Raises :class:`NetworkError` naming the file and line of a malformed row.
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
        rows.append(_parse_row(data, path, lineno))
        linenos.append(lineno)
    values = np.array(rows, dtype=float).reshape(-1, 4)
    if has_box is None:
        if any_comment_before_data:
            has_box = box_comment
        else:
            has_box = _looks_like_box(values)
    box = None
    if has_box:
        if len(values) == 0:
            raise NetworkError(f"{path}: no box row (file has no data rows)")
        try:
            box = box_array(values[0])
        except NetworkError as err:
            raise NetworkError(f"{path}:{linenos[0]}: {err}") from None
        values = values[1:]
    return box, values.copy()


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
