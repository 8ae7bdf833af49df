"""The search over the physics the paper leaves open (baselines.rig_search)."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import paper, reproduce, rig_search


def test_drawn_rigs_stay_in_the_open_ranges_and_are_valid_parameters():
    from exo_env import BowdenForceEnv

    rng = np.random.default_rng(3)
    for _ in range(50):
        rig = rig_search.draw(rng)
        assert set(rig) == set(rig_search.OPEN)
        for name, (low, high, _, _) in rig_search.OPEN.items():
            assert low <= rig[name] <= high or (name in rig_search.MAY_BE_ZERO and rig[name] == 0)
    BowdenForceEnv(params=rig)  # accepted by the model's validation


def test_the_search_judges_a_rig_as_the_reproduction_report_does():
    # The nominal rig through the search: the same verdicts and numbers as docs/reproduction.md's
    # paper set (PID/PID recalibrated on the rig, as its frozen preset was).
    result = rig_search.evaluate({})
    runs = reproduce.run_all(sweep=False)
    assert result["rows"] == [bool(r[3]) for r in reproduce.comparison_rows(runs)]
    assert tuple(result["labels"]) == rig_search.LABELS and not result["ended_early"]
    expected = [sim for _, _, sim, _ in reproduce.paper_numbers(runs)]
    assert result["numbers"][1:] == pytest.approx(expected[1:], rel=1e-12)
    assert result["numbers"][0] == pytest.approx(expected[0], abs=1e-3)


def test_the_report_counts_every_rig(tmp_path):
    results = rig_search.search(3, seed=3, workers=1, progress=False)
    text = rig_search.report(results, 3, 3)
    valid = sum(r["rows"][0] for r in results)
    assert valid > 0, "a draw whose rigs all break the friction share counts nothing"
    histogram = text.split("| rows shown | rigs |\n|---|---|\n")[1].split("\n\n")[0]
    assert sum(int(line.split("|")[2]) for line in histogram.splitlines()) == valid
    rig_search.figure(results, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 0


@pytest.mark.parametrize("argv", [["--samples", "0"], ["--workers", "0"]])
def test_bad_arguments_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit):
        rig_search.main(argv)
    assert argv[0] in capsys.readouterr().err


def test_the_command_writes_the_report_its_figure_and_every_rigs_results(tmp_path):
    out = tmp_path / "search.md"
    rig_search.main(
        [
            "--samples",
            "3",
            "--seed",
            "3",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(out),
            "--results",
            str(tmp_path / "rigs.jsonl"),
        ]
    )
    text = out.read_text()
    assert "## A calibration on the one experiment no row judges" in text
    assert "The drawn rig that fits it best" in text
    assert (tmp_path / "figures" / "search.png").exists()
    lines = (tmp_path / "rigs.jsonl").read_text().splitlines()
    assert len(lines) == 3
    assert rig_search.pd_misfit({"pd": dict(paper.PD_RUN)}) == 0.0
