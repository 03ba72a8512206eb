"""The disk cache's size limit (least recently used out), usage, clearing, and settings per call."""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from nrp_core.cache import (
    DiskCache,
    as_disk_cache,
    cache_settings,
    cache_usage,
    clear_cache,
    content_key,
    default_cache_dir,
)


def _put(cache: DiskCache, i: int, n_floats: int = 1000) -> str:
    key = content_key("test", {"i": np.array([i])}, {})
    cache.store("test", key, {"a": np.full(n_floats, float(i))})
    return key


def test_least_recently_used_entries_go_first_and_the_rest_fit(tmp_path):
    one = _put(DiskCache(tmp_path), 0)  # measure one entry's size
    size, count = cache_usage(tmp_path)
    assert count == 1
    clear_cache(tmp_path)
    cache = DiskCache(tmp_path, max_bytes=int(3.5 * size))
    keys = []
    for i in range(3):
        keys.append(_put(cache, i))
        old = time.time() - 100 + i  # distinct, increasing modification times
        os.utime(cache.path_for("test", keys[-1]), (old, old))
    assert cache.load("test", keys[0], ("a",)) is not None  # a hit: entry 0 is now the most recent
    keys.append(_put(cache, 3))  # 4 entries do not fit: the least recently used (entry 1) goes
    used, count = cache_usage(tmp_path)
    assert count == 3 and used <= 3.5 * size
    assert cache.load("test", keys[1], ("a",)) is None
    assert all(cache.load("test", k, ("a",)) is not None for k in (keys[0], keys[2], keys[3]))
    assert one == keys[0]


def test_clear_removes_only_cache_entries(tmp_path):
    _put(DiskCache(tmp_path), 1)
    keep = tmp_path / "test" / "notes.txt"
    keep.write_text("mine")
    (tmp_path / "photo.npz").write_bytes(b"x")
    freed = clear_cache(tmp_path)
    assert freed > 0 and cache_usage(tmp_path) == (0, 0)
    assert keep.read_text() == "mine" and (tmp_path / "photo.npz").exists()


def test_settings_hold_for_one_call_in_one_thread(tmp_path, monkeypatch):
    monkeypatch.setenv("NRP_CACHE_DIR", str(tmp_path / "env"))
    seen = {}
    with cache_settings(tmp_path / "mine", max_bytes=10_000):
        c = as_disk_cache(None)
        assert (c.directory, c.max_bytes) == (tmp_path / "mine", 10_000)
        t = threading.Thread(target=lambda: seen.setdefault("other", default_cache_dir()))
        t.start()
        t.join()
    assert seen["other"] == tmp_path / "env" and default_cache_dir() == tmp_path / "env"
    assert as_disk_cache(str(tmp_path / "x")).max_bytes is None  # an explicit folder: no limit
