"""stagelab.fileio: atomic writes leave either the old file or the new one."""

import errno
import os
import stat

import pytest

from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_save_figure, atomic_write, atomic_write_bytes, atomic_write_text


def test_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    atomic_write_text(target, "one")
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert [p.name for p in target.parent.iterdir()] == ["out.txt"]


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_permissions_are_those_of_an_ordinary_file(tmp_path):
    mask = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "p.txt", "x")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_save_figure_png(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    path = atomic_save_figure(fig, tmp_path / "f.png", dpi=50)
    plt.close(fig)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("existing", [True, False])
def test_a_write_failing_part_way_keeps_the_old_file_and_names_the_target(tmp_path, existing):
    target = tmp_path / "out.json"
    if existing:
        target.write_text("old")

    def fill_the_disk(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(StageConfigError, match=r"cannot write '.*out\.json': No space left on device; ") as exc:
        atomic_write(target, fill_the_disk)
    assert ("the file as it was is kept" if existing else "nothing was written") in str(exc.value)
    assert (target.read_text() == "old") if existing else not target.exists()
    assert [p.name for p in tmp_path.iterdir()] == (["out.json"] if existing else [])
