"""numpy's huge-page advice is switched off only inside nrp's heavy calls, and restored."""

import pytest

from nrp_core import memory
from nrp_core.memory import _set_madvise_hugepage


def _current_advice() -> bool:
    previous = _set_madvise_hugepage(True)
    _set_madvise_hugepage(previous)
    return previous


@pytest.mark.parametrize(
    "text, mode, stalls",
    [
        ("always defer defer+madvise [madvise] never\n", "madvise", True),
        ("always [defer] defer+madvise madvise never\n", "defer", False),
        ("[always] defer defer+madvise madvise never\n", "always", True),
        ("always defer [defer+madvise] madvise never\n", "defer+madvise", True),
        ("always defer defer+madvise madvise [never]\n", "never", False),
        ("garbage", None, False),
    ],
)
def test_defrag_mode_is_read_from_the_bracketed_word(tmp_path, text, mode, stalls):
    f = tmp_path / "defrag"
    f.write_text(text)
    assert memory.thp_defrag_mode(f) == mode
    assert memory.advice_may_stall(f) is stalls


def test_unreadable_defrag_file_means_no_stall(tmp_path):
    assert memory.thp_defrag_mode(tmp_path / "missing") is None
    assert not memory.advice_may_stall(tmp_path / "missing")


def test_advice_is_off_inside_and_restored_after_an_error(monkeypatch):
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    monkeypatch.setattr(memory, "advice_may_stall", lambda path=memory.THP_DEFRAG: True)
    seen = []

    @memory.without_hugepage_advice
    def heavy(x):
        seen.append(_current_advice())
        raise ValueError(x)

    before = _set_madvise_hugepage(True)
    try:
        with pytest.raises(ValueError):
            heavy(1)
        assert seen == [False]
        assert _current_advice() is True  # restored
        with memory.no_hugepage_advice():
            with memory.no_hugepage_advice():  # nested calls (a puzzle runs pairwise matches)
                assert _current_advice() is False
            assert _current_advice() is False
        assert _current_advice() is True
    finally:
        _set_madvise_hugepage(before)


def test_users_explicit_choice_is_respected(monkeypatch):
    monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
    monkeypatch.setattr(memory, "advice_may_stall", lambda path=memory.THP_DEFRAG: True)
    before = _set_madvise_hugepage(True)
    try:
        with memory.no_hugepage_advice():
            assert _current_advice() is True
    finally:
        _set_madvise_hugepage(before)


def test_heavy_entry_points_carry_the_guard():
    from nrp_core.match import match_shapes
    from nrp_core.parts.api import find_parts
    from nrp_core.puzzle.solve import solve_puzzle

    for f in (match_shapes, find_parts, solve_puzzle):
        assert f.__wrapped__.__name__ == f.__name__  # functools.wraps of without_hugepage_advice
