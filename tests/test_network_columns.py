"""Named per-segment columns in a fracture CSV (issue 14, build item 1): the header line, the
plain format unchanged, and a network with per-fracture a_mech,0 from a file at rest at X0."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from refstate_dfm.data import salt_cove
from refstate_dfm.geometry import NetworkError, read_network_csv
from refstate_dfm.geometry.network import read_network_table
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text
from scenes import basin
from test_fracture_groups import APERTURES, TWO_45, check_at_rest_with_per_fracture_apertures, group


def write(tmp_path: Path, text: str, name: str = "net.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_header_names_columns_after_the_segment(tmp_path) -> None:
    path = write(tmp_path, "# Domain bounding box\n0,0,10,10\n# Fracture segments\n"
                           "x0,y0,x1,y1,reference_aperture,friction\n"
                           "1,1,2,2,1e-4,0.5\n3,3,4,4,,0.4  # no aperture given\n")
    box, seg, cols = read_network_table(path)
    np.testing.assert_array_equal(box, [0, 0, 10, 10])
    np.testing.assert_array_equal(seg, [[1, 1, 2, 2], [3, 3, 4, 4]])
    assert list(cols) == ["reference_aperture", "friction"]
    np.testing.assert_array_equal(cols["friction"], [0.5, 0.4])
    assert cols["reference_aperture"][0] == 1e-4 and np.isnan(cols["reference_aperture"][1])
    box2, seg2 = read_network_csv(path)  # the columns are dropped
    np.testing.assert_array_equal(box2, box)
    np.testing.assert_array_equal(seg2, seg)
    # a header as the first line: no box
    box, seg, cols = read_network_table(write(tmp_path, "x0,y0,x1,y1,friction\n0,0,10,10,0.3\n1,1,2,2,0.2\n"))
    assert box is None and seg.shape == (2, 4)
    np.testing.assert_array_equal(cols["friction"], [0.3, 0.2])


@pytest.mark.parametrize("name", ["salt_cove_fractures.csv", "salt_cove_fractures_vertical.csv"])
def test_the_plain_format_keeps_working(name) -> None:
    path = salt_cove(vertical=name.endswith("vertical.csv"))  # the data lookup: fails, not skips, without it
    assert path.name == name
    box, seg, cols = read_network_table(path)
    assert cols == {}
    box2, seg2 = read_network_csv(path)
    np.testing.assert_array_equal(box, box2)
    np.testing.assert_array_equal(seg, seg2)
    assert seg.shape[0] > 100


def test_malformed_named_rows_are_errors_naming_line_and_column(tmp_path) -> None:
    with pytest.raises(NetworkError, match=r"net\.csv:2: expected 5 comma-separated fields"):
        read_network_table(write(tmp_path, "x0,y0,x1,y1,friction\n1,1,2,2\n"))
    with pytest.raises(NetworkError, match=r"net\.csv:2: column friction: not a number 'abc'"):
        read_network_table(write(tmp_path, "x0,y0,x1,y1,friction\n1,1,2,2,abc\n"))
    with pytest.raises(NetworkError, match=r"net\.csv:1: column 'friction' named twice"):
        read_network_table(write(tmp_path, "x0,y0,x1,y1,friction,friction\n1,1,2,2,1,1\n"))
    with pytest.raises(NetworkError, match=r"net\.csv:3: second header line"):
        read_network_table(write(tmp_path, "x0,y0,x1,y1,friction\n1,1,2,2,1\nx0,y0,x1,y1\n"))
    with pytest.raises(NetworkError, match=r"2 rows before the header"):
        read_network_table(write(tmp_path, "0,0,10,10\n1,1,2,2\nx0,y0,x1,y1,friction\n3,3,4,4,1\n"))


def file_scene(tmp_path: Path, csv: str, extra: str = "") -> str:
    write(tmp_path, csv)
    text = basin(extra, segments=TWO_45, hf=4.0).replace(f"segments = {TWO_45}", 'file = "net.csv"')
    return load_scene_text(text, base_dir=tmp_path)


def two_45_csv(header: str, values: list[str]) -> str:
    rows = ["20.0,-3070.0,45.0,-3045.0", "55.0,-3055.0,80.0,-3030.0"]
    return f"{header}\n" + "".join(f"{r},{v}\n" for r, v in zip(rows, values))


def test_a_network_with_per_fracture_apertures_from_a_file_is_at_rest_at_x0(tmp_path) -> None:
    csv = two_45_csv("x0,y0,x1,y1,reference_aperture", [repr(a) for a in APERTURES])
    model = build(file_scene(tmp_path, csv))
    assert set(np.unique(model.mdg.fracture.segment)) == {0, 1}
    check_at_rest_with_per_fracture_apertures(model, APERTURES)


def test_groups_override_file_columns_and_empty_fields_keep_the_scalar(tmp_path) -> None:
    csv = two_45_csv("x0,y0,x1,y1,friction,reference_aperture", ["0.5,", "0.4,3e-4"])
    extra = "[fracture]\nreference_aperture = 1e-4\n" + group("segments = [1]", friction=0.3)
    model = build(file_scene(tmp_path, csv, extra))
    seg = model.mdg.fracture.segment
    np.testing.assert_array_equal(model.params.friction, np.where(seg == 0, 0.5, 0.3))
    np.testing.assert_array_equal(model.params.reference_aperture, np.where(seg == 0, 1e-4, 3e-4))


def test_an_unknown_or_invalid_column_is_a_scene_error_naming_it(tmp_path) -> None:
    with pytest.raises(SceneError, match=r"fractures\.file column aperture: not a per-fracture key"):
        build(file_scene(tmp_path, two_45_csv("x0,y0,x1,y1,aperture", ["1e-4", "2e-4"])))
    with pytest.raises(SceneError, match=r"fractures\.file column friction \(segment 1\)"):
        build(file_scene(tmp_path, two_45_csv("x0,y0,x1,y1,friction", ["0.5", "-0.1"])))
