"""The kernels' cache is dropped when any kernel source changed: numba checks a cached kernel
against its own file only, so a changed helper (``_core.py``) would otherwise load old code."""

from __future__ import annotations

import shutil
from pathlib import Path

from motionopt.kernels import cache

ENTRIES = (
    "first_order.rnea_kernel-41.py311.nbi",
    "first_order.rnea_kernel-41.py311.1.nbc",
    "_core.forward-9.py311.nbi",
)
OTHER = "somebody_else.f-3.py311.nbi"


def _fill(d: Path) -> None:
    for name in (*ENTRIES, OTHER):
        (d / name).write_bytes(b"x")


def test_stale_entries_are_removed_once_and_the_stamp_written(tmp_path):
    _fill(tmp_path)
    stems = {"first_order", "_core"}
    assert cache.drop_stale(tmp_path, "abc", stems)  # no stamp yet: built from unknown sources
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([OTHER, cache.STAMP])
    assert (tmp_path / cache.STAMP).read_text().strip() == "abc"
    _fill(tmp_path)
    assert not cache.drop_stale(tmp_path, "abc", stems)  # same sources: the cache is kept
    assert all((tmp_path / n).exists() for n in ENTRIES)
    assert cache.drop_stale(tmp_path, "abd", stems)  # one source changed
    assert not any((tmp_path / n).exists() for n in ENTRIES) and (tmp_path / OTHER).exists()


def test_the_digest_covers_the_helpers_the_kernels_inline(tmp_path):
    src = Path(cache.__file__).parent
    copy = tmp_path / "kernels"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert cache.sources_digest(copy) == cache.sources_digest()
    core = copy / "_core.py"
    core.write_text(core.read_text() + "\n# changed\n")
    assert cache.sources_digest(copy) != cache.sources_digest()


def test_the_live_cache_carries_the_stamp_of_the_installed_sources():
    cache.ensure_compiled()
    for k in cache.kernels():
        stamp = Path(k._cache._cache_path) / cache.STAMP
        assert stamp.read_text().strip() == cache.sources_digest()
