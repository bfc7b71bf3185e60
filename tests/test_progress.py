"""The progress bar: drawn on a terminal, silent otherwise."""

from __future__ import annotations

from v2xsafety.progress import progress


def test_progress_draws_when_enabled(capsys):
    assert list(progress(range(4), label="work", enabled=True)) == [0, 1, 2, 3]
    err = capsys.readouterr().err
    assert "work [" in err and "4/4" in err and err.endswith("\n")


def test_progress_is_silent_when_stderr_is_not_a_terminal(capsys):
    assert list(progress(["a", "b"], label="work")) == ["a", "b"]  # pytest's stderr is no tty
    assert capsys.readouterr().err == ""
