"""Reading fracture networks: CSV files and inline segment lists."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from refstate_dfm.geometry import NetworkError, box_array, read_network_csv, segments_array

DATA = Path(os.environ.get("REFSTATE_DFM_DATA", "/work/shared/data"))
SALT_COVE = DATA / "salt_cove_fractures_vertical.csv"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "net.csv"
    path.write_text(text)
    return path


def test_reads_box_segments_comments_and_blank_lines(tmp_path):
    path = write(
        tmp_path,
        "# Domain bounding box\n0, 0, 10, 5\n\n# Fracture segments\n"
        "1,1,2,2\n   # indented comment\n3,1,4,2   # inline comment\n\n",
    )
    box, seg = read_network_csv(path)
    assert box.tolist() == [0, 0, 10, 5]
    assert seg.tolist() == [[1, 1, 2, 2], [3, 1, 4, 2]]


def test_box_detection_without_comments(tmp_path):
    box, seg = read_network_csv(write(tmp_path, "0,0,10,10\n1,1,2,2\n"))
    assert box.tolist() == [0, 0, 10, 10] and seg.shape == (1, 4)
    # a first row that does not contain the others is a segment
    box, seg = read_network_csv(write(tmp_path, "0,0,1,1\n1,1,2,2\n"))
    assert box is None and seg.shape == (2, 4)


def test_comment_without_box_word_means_no_box(tmp_path):
    box, seg = read_network_csv(write(tmp_path, "# fractures\n0,0,10,10\n1,1,2,2\n"))
    assert box is None and seg.shape == (2, 4)


def test_has_box_forced(tmp_path):
    path = write(tmp_path, "0,0,1,1\n1,1,2,2\n")
    box, seg = read_network_csv(path, has_box=True)
    assert box.tolist() == [0, 0, 1, 1] and seg.shape == (1, 4)
    box, seg = read_network_csv(write(tmp_path, "# box\n0,0,10,10\n1,1,2,2\n"), has_box=False)
    assert box is None and seg.shape == (2, 4)


def test_empty_segment_list(tmp_path):
    box, seg = read_network_csv(write(tmp_path, "# box\n0,0,1,1\n# no fractures\n"))
    assert box.tolist() == [0, 0, 1, 1] and seg.shape == (0, 4)


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("1,2,3", "expected 4 comma-separated numbers"),
        ("1,2,3,4,5", "expected 4 comma-separated numbers"),
        ("1,2,x,4", "not a number"),
        ("1,2,nan,4", "non-finite"),
        ("1;2;3;4", "expected 4 comma-separated numbers"),
    ],
)
def test_bad_row_names_file_and_line(tmp_path, row, message):
    path = write(tmp_path, f"# box\n0,0,10,10\n# segments\n1,1,2,2\n\n{row}\n3,3,4,4\n")
    with pytest.raises(NetworkError, match=message) as err:
        read_network_csv(path)
    assert f"{path}:6:" in str(err.value)


def test_bad_box_row_is_named(tmp_path):
    path = write(tmp_path, "# box\n10,0,0,10\n1,1,2,2\n")
    with pytest.raises(NetworkError, match=r"net\.csv:2: box needs xmin < xmax"):
        read_network_csv(path)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(NetworkError, match="nope.csv"):
        read_network_csv(tmp_path / "nope.csv")


def test_network_error_is_value_error():
    assert issubclass(NetworkError, ValueError)


def test_salt_cove_file():
    box, seg = read_network_csv(SALT_COVE)
    assert box.tolist() == [0.0, -4000.0, 1000.0, -3000.0]
    assert seg.shape == (231, 4)
    lengths = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    assert lengths.min() == pytest.approx(1.0075, abs=1e-4)
    assert lengths.sum() == pytest.approx(1413.5, abs=0.1)


def test_segments_array_accepts_lists_and_arrays():
    assert segments_array([[0, 0, 1, 1], (1, 1, 2, 0)]).tolist() == [[0, 0, 1, 1], [1, 1, 2, 0]]
    arr = np.arange(8.0).reshape(2, 2, 2)
    assert segments_array(arr).shape == (2, 4)
    assert segments_array([]).shape == (0, 4)
    assert segments_array(np.zeros((0, 4))).shape == (0, 4)
    out = segments_array(np.ones((3, 4), dtype=int))
    assert out.dtype == float


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ([[0, 0, 1, 1], [0, 0, 1]], "segment 1: expected 4 numbers"),
        ([[0, 0, 1, 1], [0, 0, 1, 1], ["a", 0, 1, 1]], "segment 2: expected 4 numbers"),
        ([[0, 0, 1, float("inf")]], "segment 0: non-finite"),
        (np.array([[0, 0, 1, 1], [0, np.nan, 1, 1]]), "segment 1: non-finite"),
        (np.zeros((2, 3)), "shape"),
        ("0,0,1,1", "list of"),
        (5, "list of"),
    ],
)
def test_segments_array_names_bad_segment(obj, message):
    with pytest.raises(NetworkError, match=message):
        segments_array(obj)


def test_box_array_validation():
    assert box_array([0, 1, 2, 3]).tolist() == [0, 1, 2, 3]
    for bad in ([0, 0, 0, 1], [0, 0, 1], [0, 0, 1, np.nan], [1, 0, 0, 1]):
        with pytest.raises(NetworkError):
            box_array(bad)
