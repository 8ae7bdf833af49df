"""The layering docs/architecture.md describes holds: the core's modules import each other
without a circle, and no source file outside the test folders grows past 600 lines (unit tests
beside the code count)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "rust" / "exo_core" / "src"
MAX_LINES = 600


def _module_of(path: Path) -> str:
    """The top-level module of the core a source file belongs to."""
    rel = path.relative_to(CORE)
    return rel.parts[0].removesuffix(".rs")


def _code(text: str) -> str:
    """The file without its unit tests and comments (a test may use anything)."""
    text = text.split("#[cfg(test)]\nmod tests", 1)[0]
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def _test_files() -> set[Path]:
    """Files that are test modules (declared `#[cfg(test)] mod name;`, or under
    `#[cfg(all(test, ...))]`, beside their parent)."""
    out = set()
    for path in CORE.rglob("*.rs"):
        folder = path.parent if path.name == "mod.rs" else path.with_suffix("")
        for name in re.findall(
            r"#\[cfg\((?:test|all\(test[^\]]*\))\)\]\s*mod\s+([a-z_]+)\s*;", path.read_text()
        ):
            out |= {folder / f"{name}.rs", folder / name / "mod.rs"}
    return out


def core_imports() -> dict[str, set[str]]:
    """Top-level module -> the top-level modules it names through `crate::` (outside tests)."""
    modules = {_module_of(p) for p in CORE.rglob("*.rs")} - {"lib"}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    tests = _test_files()
    for path in CORE.rglob("*.rs"):
        module = _module_of(path)
        if module == "lib" or path in tests:
            continue
        code = _code(path.read_text())
        for target in re.findall(r"crate::([a-z_]+)", code):
            if target in modules and target != module:
                graph[module].add(target)
        # `crate::{a, b::c}` groups
        for group in re.findall(r"crate::\{([^}]*)\}", code):
            for target in re.findall(r"(?:^|,)\s*([a-z_]+)", group):
                if target in modules and target != module:
                    graph[module].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_core_modules_import_each_other_without_a_circle():
    graph = core_imports()
    assert graph["env"] >= {"control", "observation", "plant"}, graph["env"]
    assert "env" not in graph["control"] and "env" not in graph["observation"]
    assert find_cycle(graph) is None, f"import circle: {' -> '.join(find_cycle(graph) or [])}"


def test_no_source_file_outside_the_tests_is_over_600_lines():
    sources = [
        *ROOT.glob("rust/*/src/**/*.rs"),
        *(
            p
            for d in ("exo_env", "baselines", "agents", "exo_bench", "benchmarks")
            for p in (ROOT / d).rglob("*.py")
        ),
    ]
    long = {}
    for path in sources:
        if (n := path.read_text().count("\n")) > MAX_LINES:
            long[str(path.relative_to(ROOT))] = n
    assert not long, long
