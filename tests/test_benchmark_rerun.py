"""A rerun of the committed benchmark configuration reproduces docs/benchmark/results.csv.

The full run takes minutes on two cores, so the test reruns a fixed subset of it through the
same path (``run_benchmark``, every committed policy spec, the committed grid restricted):
the first and the last friction and stiffness of the committed grid, every reference, the
first noise seed and the first eight held-out episodes. An episode's row does not depend on
which other episodes share its batch, so the subset's CSV must be, byte for byte, the committed
header and the committed rows of those conditions.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from exo_bench import Grid, run_benchmark
from exo_env.seeds import GRID_SEED, TEST_SEED

COMMITTED = Path(__file__).resolve().parent.parent / "docs" / "benchmark"
HELDOUT = 8


def subset() -> tuple[list[str], Grid]:
    meta = json.loads((COMMITTED / "metadata.json").read_text())
    grid = meta["grid"]
    specs = [f"{p['label']}={p['spec']}" for p in meta["policies"]]
    small = {
        "mu_theta": [grid["mu_theta"][0], grid["mu_theta"][-1]],
        "spring_stiffness": [grid["spring_stiffness"][0], grid["spring_stiffness"][-1]],
        "references": grid["references"],
        "seeds": 1,
        "heldout": min(HELDOUT, grid["heldout"]),
    }
    return specs, Grid.from_dict(small)


def test_a_rerun_reproduces_the_committed_rows_byte_for_byte(tmp_path):
    specs, grid = subset()
    run_benchmark(specs, grid, tmp_path, progress=False, figures=False)
    lines = (COMMITTED / "results.csv").read_text().splitlines(keepends=True)
    header = next(csv.reader(io.StringIO(lines[0])))
    keep = [lines[0]]
    for line in lines[1:]:
        row = dict(zip(header, next(csv.reader(io.StringIO(line))), strict=True))
        seed = int(row["seed"])
        if row["group"] == "heldout":
            chosen = seed < TEST_SEED + grid.heldout
        else:
            chosen = (
                seed < GRID_SEED + grid.seeds
                and float(row["mu_theta"]) in grid.mu_theta
                and float(row["spring_stiffness"]) in grid.spring_stiffness
            )
        if chosen:
            keep.append(line)
    assert len(keep) == 1 + len(specs) * len(grid.conditions())
    assert (tmp_path / "results.csv").read_bytes() == "".join(keep).encode()
