"""The Python examples of docs/python.md (the README's "From Python" until issue 23) run."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "python.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)


def test_python_page_has_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("code", BLOCKS)
def test_python_page_example_runs(code, capsys):
    exec(compile(code, str(PAGE), "exec"), {})  # our own docs page
