"""The README's Python blocks run, in order and in one namespace, as a reader runs them."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_has_python_blocks():
    assert len(python_blocks(README.read_text())) >= 4


def test_the_readme_python_blocks_run_in_order():
    scope: dict = {"__name__": "readme"}
    for i, block in enumerate(python_blocks(README.read_text())):
        try:
            exec(compile(block, f"README.md python block {i + 1}", "exec"), scope)  # noqa: S102
        except Exception as err:  # the failing block, named
            raise AssertionError(f"README.md python block {i + 1} fails: {err!r}") from err
