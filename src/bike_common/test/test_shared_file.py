import pytest

from bike_common.rosenv import shared_file


def test_found_next_to_the_repository_and_missing_fails(tmp_path, monkeypatch):
    (tmp_path / "repo").mkdir()
    (tmp_path / "shared" / "tools").mkdir(parents=True)
    (tmp_path / "shared" / "tools" / "check.py").write_text("")
    monkeypatch.setenv("BIKE_ROOT", str(tmp_path / "repo"))
    assert shared_file("tools", "check.py") == tmp_path / "shared" / "tools" / "check.py"
    with pytest.raises(FileNotFoundError, match="gone.py"):
        shared_file("tools", "gone.py")
