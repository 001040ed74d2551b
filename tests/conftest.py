"""Fixtures shared by several test files."""

from __future__ import annotations

import pytest

from brachium.models import compile_cache


@pytest.fixture
def compiler_calls(monkeypatch) -> list[list[str]]:
    """The C compiler invocations made during the test (the compiler still runs)."""
    seen: list[list[str]] = []
    real = compile_cache.run_compiler

    def counting(cmd: list[str]) -> None:
        seen.append(cmd)
        real(cmd)

    monkeypatch.setattr(compile_cache, "run_compiler", counting)
    return seen
