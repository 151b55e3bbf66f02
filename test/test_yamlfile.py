"""The one YAML reader behind every file loader (onejoc_ros/yamlfile.py)."""
from __future__ import annotations

import pytest

from onejoc_ros.cell import CellError, load_cell
from onejoc_ros.mechanics import PartError, load_part
from onejoc_ros.recipe import RecipeError, load_recipe
from onejoc_ros.stack.description import StackError, load_stack
from onejoc_ros.vision.calibration import CalibrationError, load_camera_info_yaml
from onejoc_ros.yamlfile import read_yaml


class _Oops(ValueError):
    pass


def test_reads_a_document_with_or_without_a_byte_order_mark(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_bytes(b"\xef\xbb\xbfa: [1, 2.5]\n")
    assert read_yaml(f, _Oops, "thing") == {"a": [1, 2.5]}
    f.write_text("")
    assert read_yaml(f, _Oops, "thing") is None


@pytest.mark.parametrize("content, message", [
    (b"n: 1\na: b: c\n", r"thing .*a\.yaml is not valid YAML: mapping values are not allowed here \(line 2, column 5\)"),
    (b"a: \xff\xfe\n", r"thing .*a\.yaml is not UTF-8 text \(byte 3: invalid start byte\)"),
    (b"a: !!python/object:os.system x\n", r"thing .*a\.yaml is not valid YAML"),   # safe loading only
])
def test_bad_files_raise_the_callers_error_naming_kind_path_and_place(tmp_path, content, message):
    f = tmp_path / "a.yaml"
    f.write_bytes(content)
    with pytest.raises(_Oops, match=message):
        read_yaml(f, _Oops, "thing")


def test_a_missing_file_or_a_folder_cannot_be_read(tmp_path):
    for path in (tmp_path / "missing.yaml", tmp_path):
        with pytest.raises(_Oops, match=r"cannot read thing "):
            read_yaml(path, _Oops, "thing")


@pytest.mark.parametrize("loader, error, what", [
    (load_part, PartError, "part file"), (load_cell, CellError, "cell file"), (load_recipe, RecipeError, "recipe"),
    (load_stack, StackError, "stack description"), (load_camera_info_yaml, CalibrationError, "camera info")])
def test_every_loader_names_its_kind_of_file_the_same_way(tmp_path, loader, error, what):
    f = tmp_path / "broken.yaml"
    f.write_bytes(b"key: [unclosed\n")
    with pytest.raises(error, match=rf"^{what} .*broken\.yaml is not valid YAML: .*\(line 2, column 1\)$"):
        loader(f)
    f.write_bytes(b"key: \xc3\x28\n")
    with pytest.raises(error, match=rf"^{what} .*broken\.yaml is not UTF-8 text"):
        loader(f)
