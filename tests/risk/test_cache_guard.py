"""The numba cache guard: stale entries go when any source of the subpackage changes."""

from riskplan.risk.cache_guard import STAMP, refresh, sources_digest


def test_stale_entries_are_removed_and_fresh_ones_kept(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    entry = cache / "a.f-1.py311.1.nbc"
    index = cache / "a.f-1.py311.nbi"
    other = cache / "a.cpython-311.pyc"
    for f in (entry, index, other):
        f.write_bytes(b"0")
    assert refresh(tmp_path) is True                 # no stamp yet: entries of unknown origin go
    assert not entry.exists() and not index.exists() and other.exists()
    assert (cache / STAMP).read_text() == sources_digest(tmp_path)
    entry.write_bytes(b"0")
    assert refresh(tmp_path) is False and entry.exists()       # sources unchanged: kept
    (tmp_path / "b.py").write_text("y = 3\n")                  # a callee's file changed
    assert refresh(tmp_path) is True and not entry.exists()
