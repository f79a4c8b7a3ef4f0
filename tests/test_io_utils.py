"""motionopt.io_utils: atomic writes leave the old file or the new one, and no litter."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from motionopt import io_utils
from motionopt.io_utils import atomic_path, atomic_write_bytes, atomic_write_text


def _listing(d):
    return sorted(p.name for p in d.iterdir())


def test_write_text_and_bytes(tmp_path):
    p = atomic_write_text(tmp_path / "a.json", '{"x": "é"}')
    assert p == tmp_path / "a.json"
    assert p.read_text(encoding="utf-8") == '{"x": "é"}'
    atomic_write_text(p, "second")  # replaces an existing file
    assert p.read_text() == "second"
    b = atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01\xff")
    assert b.read_bytes() == b"\x00\x01\xff"
    assert _listing(tmp_path) == ["a.json", "b.bin"]


def test_new_file_gets_normal_permissions(tmp_path):
    p = atomic_write_text(tmp_path / "perm.txt", "x")
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~io_utils._UMASK


def test_atomic_path_keeps_suffix_for_format_sniffing_writers(tmp_path):
    target = tmp_path / "result.npz"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".npz" and tmp != target
        np.savez(tmp, q=np.arange(3.0))  # would append ".npz" to a name without it
    assert _listing(tmp_path) == ["result.npz"]
    np.testing.assert_array_equal(np.load(target)["q"], np.arange(3.0))


def test_failure_mid_write_keeps_previous_file_and_removes_temp(tmp_path):
    target = tmp_path / "data.txt"
    target.write_text("old content")
    with pytest.raises(RuntimeError, match="disk on fire"), atomic_path(target) as tmp:
        with open(tmp, "w") as f:
            f.write("half of the new")
            f.flush()
        raise RuntimeError("disk on fire")
    assert target.read_text() == "old content"
    assert _listing(tmp_path) == ["data.txt"]


def test_failure_without_previous_file_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "new.png") as tmp:
        tmp.write_bytes(b"partial")
        raise KeyboardInterrupt
    assert _listing(tmp_path) == []


def test_failing_replace_keeps_previous_file(tmp_path, monkeypatch):
    target = tmp_path / "x.txt"
    target.write_text("old")

    def broken_replace(src, dst):
        raise OSError("replace failed")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="replace failed"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["x.txt"]


def test_bad_data_type_leaves_no_temp(tmp_path):
    with pytest.raises(TypeError):
        atomic_write_text(tmp_path / "t.txt", b"bytes, not str")  # type: ignore[arg-type]
    assert _listing(tmp_path) == []


def test_writes_through_a_symlink(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_missing_directory_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "nope" / "f.txt", "x")
