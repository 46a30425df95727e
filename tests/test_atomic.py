"""The one atomic writer: the old file or the new one, never half; nothing left behind on an error."""

import pytest

from jaxpursuit.runs.atomic import replacing, write_json_atomic, write_text_atomic


def test_an_error_mid_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "results.json"
    write_text_atomic(path, "old\n")
    with pytest.raises(RuntimeError), replacing(path) as tmp:
        tmp.write_text("half of the ne")
        raise RuntimeError("killed")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_writes_replace_whole_and_keep_the_suffix_for_the_writer(tmp_path):
    path = write_json_atomic(tmp_path / "sub" / "a.json", {"x": 1})
    assert path.read_text() == '{\n  "x": 1\n}\n'
    with replacing(tmp_path / "fig.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path  # same directory: the rename is atomic
        tmp.write_bytes(b"png")
    assert (tmp_path / "fig.png").read_bytes() == b"png"
