"""rgbd_mcl._files: a file is replaced whole or not at all, and nothing of the user's is touched."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rgbd_mcl import _files
from rgbd_mcl._files import creating, replacing, writing_named
from rgbd_mcl.errors import ConfigError


def test_a_file_appears_whole_in_a_new_folder_with_the_umasks_permissions(tmp_path: Path) -> None:
    target = tmp_path / "new" / "deeper" / "out.txt"
    old = os.umask(0o022)
    try:
        with replacing(target) as tmp:
            assert tmp.parent == target.parent and tmp.name.startswith(".out.txt.") and tmp.suffix == ".txt"
            tmp.write_text("all of it\n")
            assert not target.exists()  # nothing at the name until the block ends
    finally:
        os.umask(old)
    assert target.read_text() == "all of it\n"
    assert target.stat().st_mode & 0o777 == 0o644  # as open() would make it, not a temporary file's 0o600
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.txt"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("before\n")
    with pytest.raises(RuntimeError), replacing(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "before\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_a_users_file_named_like_a_temporary_is_never_touched(tmp_path: Path) -> None:
    # the writers used NAME.tmp: a user's out.txt.tmp was overwritten, then renamed away
    for name in ("out.txt.tmp", ".out.txt.tmp"):
        (tmp_path / name).write_text("the user's\n")
    with replacing(tmp_path / "out.txt") as tmp:
        tmp.write_text("ours\n")
    assert (tmp_path / "out.txt").read_text() == "ours\n"
    assert all((tmp_path / name).read_text() == "the user's\n" for name in ("out.txt.tmp", ".out.txt.tmp"))


def test_a_full_disk_names_the_file_it_could_not_write(tmp_path: Path) -> None:
    import errno

    target = tmp_path / "summary.json"
    with pytest.raises(OSError) as info, replacing(target):  # said "No space left on device" of no file
        raise OSError(errno.ENOSPC, "No space left on device")
    assert info.value.filename == str(target) and not list(tmp_path.iterdir())
    with pytest.raises(OSError) as info, writing_named(tmp_path / "000001.png"):
        raise OSError(errno.ENOSPC, "No space left on device")
    assert info.value.filename == str(tmp_path / "000001.png")
    with pytest.raises(OSError) as info, writing_named(tmp_path / "a"):  # one naming its file keeps it
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", "elsewhere")
    assert info.value.filename == "elsewhere"


def test_a_new_output_is_made_whole_with_nothing_left_beside_it(tmp_path: Path) -> None:
    target = tmp_path / "new" / "map.ply"
    with creating(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".ply" and not target.exists()
        tmp.write_text("ours\n")
    assert target.read_text() == "ours\n" and sorted(p.name for p in target.parent.iterdir()) == ["map.ply"]


@pytest.mark.parametrize("links", [True, False])
def test_a_file_that_appears_while_a_command_runs_is_left_as_it_is(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, links: bool
) -> None:
    """The output was checked to be new when the command started; a second run or the user put a file
    there before it finished: that file stays, and the result goes beside it under the first free name."""
    if not links:  # a file system without hard links: checked just before the rename instead
        def no_link(src: object, dst: object) -> None:
            raise PermissionError(1, "Operation not permitted")
        monkeypatch.setattr(_files.os, "link", no_link)
    target = tmp_path / "odometry.txt"
    (tmp_path / "odometry-2.txt").write_text("an earlier one\n")
    with pytest.raises(ConfigError) as info, creating(target) as tmp:
        tmp.write_text("ours\n")
        target.write_text("the user's\n")
    kept = tmp_path / "odometry-3.txt"
    assert str(info.value) == (f"{target}: appeared while this ran; left as it is (nothing is overwritten), "
                               f"the result is in {kept}")
    assert target.read_text() == "the user's\n" and kept.read_text() == "ours\n"
    assert (tmp_path / "odometry-2.txt").read_text() == "an earlier one\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odometry-2.txt", "odometry-3.txt", "odometry.txt"]


def test_a_failed_new_output_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), creating(tmp_path / "out.json") as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert not list(tmp_path.iterdir())
