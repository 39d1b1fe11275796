import pytest

from bike_model.yaml_file import read_yaml


class Bad(ValueError):
    pass


def test_reads_yaml_and_an_empty_file(tmp_path):
    (tmp_path / "a.yaml").write_text("a: 1\nb: [2, 3]\n")
    (tmp_path / "empty.yaml").write_text("")
    assert read_yaml(tmp_path / "a.yaml") == {"a": 1, "b": [2, 3]}
    assert read_yaml(tmp_path / "empty.yaml") is None


def test_errors_name_the_path_on_one_line(tmp_path):
    with pytest.raises(Bad, match=r"missing\.yaml: cannot read: "):
        read_yaml(tmp_path / "missing.yaml", Bad)
    with pytest.raises(Bad, match="cannot read"):
        read_yaml(tmp_path, Bad)                      # a directory
    (tmp_path / "bad.yaml").write_text("a: [1, 2\nb: 3\n")
    with pytest.raises(Bad, match=r"bad\.yaml: invalid YAML: ") as info:
        read_yaml(tmp_path / "bad.yaml", Bad)
    assert "\n" not in str(info.value)
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(Bad, match="not a UTF-8 text file"):
        read_yaml(tmp_path / "bin.yaml", Bad)
