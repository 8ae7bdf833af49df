"""The documentation's parameter table is the code's."""

from __future__ import annotations

from pathlib import Path

import exo_env

DOC = Path(__file__).resolve().parent.parent / "docs" / "model.md"


def test_every_parameter_is_documented_with_its_default_and_range():
    rows = {
        line.split("|")[1].strip().strip("`"): [c.strip() for c in line.split("|")[1:-1]]
        for line in DOC.read_text().splitlines()
        if line.startswith("| `")
    }
    ranges = exo_env.training_ranges()
    for spec in exo_env.param_specs():
        row = rows.get(spec["name"])
        assert row is not None, f"{spec['name']} missing from docs/model.md"
        assert row[1] == f"{spec['default']:.6g}", spec["name"]
        assert row[2] == f"{spec['min']:.4g} – {spec['max']:.4g}", spec["name"]
        r = ranges.get(spec["name"])
        expected = f"{r[0]:.4g} – {r[1]:.4g}" if r else "fixed"
        assert row[3].startswith(expected), spec["name"]
