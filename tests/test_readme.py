"""The README's code runs: its Python blocks in order and in one namespace, as a reader runs
them, and its shell commands in their cheapest form; its headline figures are the committed
benchmark's."""

from __future__ import annotations

import os
import re
import sys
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


def shell_lines(text: str) -> list[str]:
    """Every command of the README's ``sh`` blocks (comments dropped)."""
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            command = line.split("#", 1)[0].strip()
            if command:
                lines.append(command)
    return lines


class Parsed(Exception):
    """Raised once a command line has parsed: the cheapest run of a command."""


def test_the_readme_shell_commands_parse(monkeypatch):
    """Each ``make`` target exists (a dry run), and each CLI command's arguments parse with the
    program's own parser, which then stops before doing the work."""
    import argparse
    import importlib
    import shlex
    import shutil
    import subprocess
    from importlib.metadata import distribution

    # The project's own programs are parsed; another program (pip, maturin) must only exist.
    scripts = {
        e.name: e.value
        for e in distribution("exo-env").entry_points
        if e.group == "console_scripts"
    }
    venv_bin = Path(sys.executable).parent
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        raise Parsed(original(self, args, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    commands = shell_lines(README.read_text())
    assert len(commands) >= 8
    for command in commands:
        words = shlex.split(command)
        program = words[0].removeprefix(".venv/bin/")
        if program == "make":
            dry = subprocess.run(["make", "-n", *words[1:]], cwd=README.parent, capture_output=True)
            assert dry.returncode == 0, f"README: {command!r}: {dry.stderr.decode()}"
            continue
        if program not in scripts:
            found = shutil.which(program, path=f"{venv_bin}:{os.environ.get('PATH', '')}")
            assert found, f"README: {command!r} runs {program!r}, which is not installed"
            continue
        module, _, function = scripts[program].partition(":")
        main = getattr(importlib.import_module(module), function)
        try:
            main(words[1:])
        except Parsed:
            continue
        except SystemExit as err:
            raise AssertionError(f"README: {command!r} does not parse (exit {err.code})") from err
        raise AssertionError(f"README: {command!r} never parsed its arguments")


def test_the_readme_headline_is_the_committed_benchmarks():
    # Each row of the README's held-out table names a policy of docs/benchmark/report.md (the
    # longest label the row contains) and gives that policy's held-out RMSE as the report does.
    report = (README.parent / "docs" / "benchmark" / "report.md").read_text()
    summary = report.split("\n| policy | kind | held-out RMSE (N) |", 1)[1].split("\n\n", 1)[0]
    held_out = {}
    for line in summary.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) > 3 and re.fullmatch(r"\d+\.\d+ ± \d+\.\d+", cells[2]):
            held_out[cells[0]] = cells[2]
    assert len(held_out) >= 10
    text = README.read_text()
    table = text.split("| policy | held-out RMSE (N) |\n|---|---|\n", 1)[1].split("\n\n", 1)[0]
    rows = table.splitlines()
    assert len(rows) >= 5
    for row in rows:
        label, value = (c.strip() for c in row.strip("|").split("|"))
        plain = label.replace("`", "")
        policy = max((p for p in held_out if p in plain), key=len)
        assert value == held_out[policy], (label, policy)
