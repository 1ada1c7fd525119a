"""Atomic output files: complete or absent, with ordinary permissions."""

import os
import stat

import pytest

from robustpiezo.files import save_figure, write_bytes, write_text


def test_write_replaces_whole_file_with_umask_permissions(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    write_text(path, "new content")
    assert path.read_text() == "new content"
    mode = stat.S_IMODE(os.stat(path).st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temporary left


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "fig.png"
    path.write_bytes(b"old")

    class Broken:
        def savefig(self, *args, **kwargs):
            raise RuntimeError("renderer failed")

    with pytest.raises(RuntimeError, match="renderer failed"):
        save_figure(Broken(), path)
    with pytest.raises(TypeError):
        write_bytes(path, "not bytes")  # type: ignore[arg-type]
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]
