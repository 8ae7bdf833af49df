"""Aggregates, tables and the files of a benchmark run (its figures: :mod:`exo_bench.plots`)."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_bench.metrics import EPISODE_MARGIN, episode_differences, format_ci, mean_ci

#: Column order of the tidy CSV (peak columns follow, as many as the references have).
COLUMNS = [
    "policy",
    "kind",
    "group",
    "reference",
    "mu_theta",
    "spring_stiffness",
    "seed",
    "ood",
    "steps",
    "terminated",
    "rmse",
    "nrmse",
    "max_error",
    "lag_ms",
    "peak_ratio",
    "overshoot",
    "mean_abs_command",
    "mean_abs_dcommand",
]


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    extra = sorted({k for r in rows for k in r} - set(COLUMNS))
    return COLUMNS + extra


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    cols = columns(rows)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, math.nan)) for k in cols})


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return v


def _grid_key(r: dict[str, Any]) -> tuple:
    return (r["reference"], r["spring_stiffness"], r["mu_theta"])


def seed_means(rows: Sequence[dict[str, Any]], metric: str) -> dict[int, float]:
    """Per noise seed, the mean of ``metric`` over the rows' conditions."""
    by_seed: dict[int, list[float]] = defaultdict(list)
    for r in rows:
        by_seed[r["seed"]].append(r[metric])
    return {s: float(np.mean(v)) for s, v in sorted(by_seed.items())}


def paired(
    rows: Sequence[dict[str, Any]], reference: Sequence[dict[str, Any]], metric: str = "rmse"
) -> tuple[float, float, float]:
    """Paired difference ``rows − reference`` of ``metric`` over matching (condition, seed).

    Returns the mean difference with its 95 % half-width (over seeds of the grid, over
    episodes of the held-out set) and the difference relative to the reference's mean (%).
    """
    ref = {(_grid_key(r), r["seed"]): r[metric] for r in reference}
    by_seed: dict[int, float] = {}  # a held-out episode is matched by seed, to the first
    for x in reference:
        by_seed.setdefault(x["seed"], x[metric])
    diffs: dict[int, list[float]] = defaultdict(list)
    base: list[float] = []
    for r in rows:
        key = (_grid_key(r), r["seed"]) if r["group"] == "grid" else (None, r["seed"])
        if r["group"] == "heldout":
            if r["seed"] not in by_seed:
                continue
            other = by_seed[r["seed"]]
        else:
            if key not in ref:
                continue
            other = ref[key]
        unit = r["seed"] if r["group"] == "grid" else len(diffs)
        diffs[unit].append(r[metric] - other)
        base.append(other)
    if not base:
        return math.nan, math.nan, math.nan
    per_unit = [float(np.mean(v)) for v in diffs.values()]
    mean, ci = mean_ci(per_unit)
    return mean, ci, 100.0 * mean / float(np.mean(base))


class Results:
    """The rows of a run, indexed for tables and figures."""

    def __init__(self, rows: Sequence[dict[str, Any]], reference_label: str | None) -> None:
        self.rows = list(rows)
        self._by_policy: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in self.rows:
            self._by_policy[r["policy"]].append(r)
        self.policies = list(self._by_policy)
        self.reference_label = reference_label if reference_label in self.policies else None
        self.best_label = self.best_deployable()

    def best_deployable(self) -> str | None:
        """The deployable classical policy (kind ``classical``) with the lowest held-out mean
        RMSE (the in-distribution grid's where there is no held-out set)."""
        scores = {}
        for p in self.policies:
            rows = self.select(p)
            if rows[0]["kind"] != "classical":
                continue
            held = [r["rmse"] for r in rows if r["group"] == "heldout"]
            grid = [r["rmse"] for r in rows if r["group"] == "grid" and not r["ood"]]
            values = held or grid
            if values:
                scores[p] = float(np.mean(values))
        return min(scores, key=scores.get) if scores else None

    def select(self, policy: str | None = None, **where: Any) -> list[dict[str, Any]]:
        """The rows of ``policy`` (every policy's with ``None``) whose entries equal ``where``'s,
        in run order."""
        rows = self.rows if policy is None else self._by_policy.get(policy, [])
        return [r for r in rows if all(r[k] == v for k, v in where.items())]

    def values(self, key: str, **where: Any) -> list[Any]:
        return list(dict.fromkeys(r[key] for r in self.select(**where)))

    def summary(self) -> list[dict[str, Any]]:
        """One row per policy: held-out set and grid (in and out of distribution)."""
        out = []
        for p in self.policies:
            entry: dict[str, Any] = {"policy": p, "kind": self.select(p)[0]["kind"]}
            held = self.select(p, group="heldout")
            if held:
                entry["heldout_rmse"] = mean_ci([r["rmse"] for r in held])
                entry["heldout_max_error"] = mean_ci([r["max_error"] for r in held])
                entry["heldout_terminations"] = sum(r["terminated"] for r in held)
                entry["heldout_episodes"] = len(held)
            for name, ood in (("id", False), ("ood", True)):
                rows = self.select(p, group="grid", ood=ood)
                if rows:
                    entry[f"grid_{name}_rmse"] = mean_ci(list(seed_means(rows, "rmse").values()))
                    entry[f"grid_{name}_terminations"] = sum(r["terminated"] for r in rows)
                    entry[f"grid_{name}_episodes"] = len(rows)
            for key, other in (("reference", self.reference_label), ("best", self.best_label)):
                if other is None or p == other:
                    continue
                for group in ("heldout", "grid"):
                    mine = self.select(p, group=group)
                    theirs = self.select(other, group=group)
                    if mine and theirs:
                        entry[f"{group}_vs_{key}"] = paired(mine, theirs)
            out.append(entry)
        return out

    def cell(self, policy: str, metric: str = "rmse", **where: Any) -> tuple[float, float]:
        rows = self.select(policy, group="grid", **where)
        return mean_ci(list(seed_means(rows, metric).values())) if rows else (math.nan, math.nan)


@dataclass(frozen=True)
class CellDelta:
    """A residual agent against its own base in one grid cell: the paired difference of RMSE
    over noise seeds (agent − base) with its 95 % half-width."""

    reference: str
    spring_stiffness: float
    mu_theta: float
    mean: float
    ci: float

    @property
    def worse(self) -> bool:
        """Significantly worse than the base: the whole interval above zero."""
        return self.mean - self.ci > 0.0

    @property
    def better(self) -> bool:
        return self.mean + self.ci < 0.0


def against_base(res: Results, agent: str, base: str) -> list[CellDelta]:
    """``agent`` against ``base`` in every in-distribution grid cell both were run on."""
    out = []
    theirs = {(_grid_key(r), r["seed"]): r["rmse"] for r in res.select(base, group="grid")}
    cells: dict[tuple, list[float]] = defaultdict(list)
    for r in res.select(agent, group="grid", ood=False):
        key = (_grid_key(r), r["seed"])
        if key in theirs:
            cells[_grid_key(r)].append(r["rmse"] - theirs[key])
    for (reference, k, mu), diffs in sorted(cells.items()):
        mean, ci = mean_ci(diffs)
        out.append(CellDelta(reference, k, mu, mean, ci))
    return out


def markdown_against_base(res: Results, bases: dict[str, str]) -> str:
    """For every residual agent (``bases``: agent label → its base's label), the
    in-distribution grid cells where it is significantly worse or better than its own base."""
    lines = [
        "| agent | its base | cells | significantly worse | significantly better | "
        "the worse cells (reference, μΘ, k_s: Δ RMSE) |",
        "|---|---|---|---|---|---|",
    ]
    for agent, base in bases.items():
        if agent not in res.policies or base not in res.policies:
            continue
        deltas = against_base(res, agent, base)
        worse = [d for d in deltas if d.worse]
        listed = "; ".join(
            f"{d.reference}, {d.mu_theta:g}, {d.spring_stiffness:g}: {d.mean:+.2f} ± {d.ci:.2f} N"
            for d in worse
        )
        lines.append(
            f"| {agent} | {base} | {len(deltas)} | {len(worse)} | "
            f"{sum(d.better for d in deltas)} | {listed or '–'} |"
        )
    return "\n".join(lines)


def markdown_heldout_against_base(res: Results, bases: dict[str, str]) -> str:
    """For every residual agent (``bases``: agent label → its base's label), its held-out
    episodes against its base's, episode by episode (:func:`episode_differences`, by
    :data:`EPISODE_MARGIN`)."""
    from exo_env.seeds import TEST_SEED

    lines = [
        "| agent | its base | episodes | Δ RMSE (N) | worse by more than "
        f"{EPISODE_MARGIN:g} N | better by more than {EPISODE_MARGIN:g} N | the worst episode "
        "(index: agent / base RMSE) |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent, base in bases.items():
        mine = {r["seed"]: r["rmse"] for r in res.select(agent, group="heldout")}
        theirs = {r["seed"]: r["rmse"] for r in res.select(base, group="heldout")}
        seeds = sorted(set(mine) & set(theirs))
        if not seeds:
            continue
        c = episode_differences(
            [mine[s] for s in seeds], [theirs[s] for s in seeds], EPISODE_MARGIN
        )
        w = c["worst"]
        lines.append(
            f"| {agent} | {base} | {len(seeds)} | "
            f"{format_ci(c['difference']['mean'], c['difference']['ci95'])} | {c['worse']} | "
            f"{c['better']} | {seeds[w['index']] - TEST_SEED}: {w['rmse']:.2f} / "
            f"{w['rmse_other']:.2f} N |"
        )
    return "\n".join(lines)


def markdown_headline(res: Results) -> str:
    """The best learned agent (lowest held-out mean RMSE) against the best deployable classical
    policy and the reference: held-out means, paired differences, and the in-distribution grid
    cells where each is significantly better."""
    learned = {
        p: float(np.mean([r["rmse"] for r in res.select(p, group="heldout")]))
        for p in res.policies
        if res.select(p)[0]["kind"] in ("residual RL", "pure RL") and res.select(p, group="heldout")
    }
    if not learned:
        return ""
    agent = min(learned, key=learned.__getitem__)
    held = mean_ci([r["rmse"] for r in res.select(agent, group="heldout")])
    lines = [
        f"Best learned agent on the held-out set: **{agent}**, {format_ci(*held)} N.",
        "",
        "| against | its held-out RMSE (N) | Δ held-out (agent − it) | grid cells (in "
        "distribution) where the agent is significantly better / worse |",
        "|---|---|---|---|",
    ]
    for other in dict.fromkeys(x for x in (res.best_label, res.reference_label) if x):
        theirs = mean_ci([r["rmse"] for r in res.select(other, group="heldout")])
        delta = paired(res.select(agent, group="heldout"), res.select(other, group="heldout"))
        cells = against_base(res, agent, other)
        lines.append(
            f"| {other} | {format_ci(*theirs)} | {_delta(delta)} | "
            f"{sum(d.better for d in cells)} / {sum(d.worse for d in cells)} of {len(cells)} |"
        )
    return "\n".join(lines)


def markdown_summary(res: Results) -> str:
    ref = res.reference_label or "–"
    best = res.best_label or "–"
    lines = [
        f"| policy | kind | held-out RMSE (N) | held-out max \\|error\\| (N) | Δ RMSE vs {ref} "
        f"(held-out) | Δ RMSE vs {best}, the best deployable (held-out) | grid RMSE, in "
        f"distribution (N) | grid RMSE, OOD (N) | Δ RMSE vs {ref} (grid) | Δ RMSE vs {best} "
        "(grid) | safety terminations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in res.summary():
        held = e.get("heldout_rmse", (math.nan, math.nan))
        worst = e.get("heldout_max_error", (math.nan, math.nan))
        d_held = _delta(e.get("heldout_vs_reference"))
        d_grid = _delta(e.get("grid_vs_reference"))
        b_held = _delta(e.get("heldout_vs_best"))
        b_grid = _delta(e.get("grid_vs_best"))
        terms = sum(
            e.get(k, 0)
            for k in ("heldout_terminations", "grid_id_terminations", "grid_ood_terminations")
        )
        episodes = sum(
            e.get(k, 0) for k in ("heldout_episodes", "grid_id_episodes", "grid_ood_episodes")
        )
        lines.append(
            f"| {e['policy']} | {e['kind']} | {format_ci(*held)} | {format_ci(*worst, 1)} | "
            f"{d_held} | {b_held} | "
            f"{format_ci(*e.get('grid_id_rmse', (math.nan, math.nan)))} | "
            f"{format_ci(*e.get('grid_ood_rmse', (math.nan, math.nan)))} | {d_grid} | "
            f"{b_grid} | {terms} / {episodes} |"
        )
    return "\n".join(lines)


def _delta(d: tuple[float, float, float] | None) -> str:
    if d is None or math.isnan(d[0]):
        return "–"
    mean, ci, rel = d
    ci_text = "" if math.isnan(ci) else f" ± {ci:.2f}"
    return f"{mean:+.2f}{ci_text} N ({rel:+.1f} %)"


def markdown_friction_tables(res: Results, reference: str = "knee") -> str:
    out = []
    for k in res.values("spring_stiffness", group="grid", reference=reference):
        out.append(
            f"\n**{reference}, k_s = {k:g} N/m** — RMSE (N), mean ± 95 % CI over noise seeds; "
            "† out of the training ranges\n"
        )
        out.append("| μΘ | " + " | ".join(res.policies) + " |")
        out.append("|---" * (len(res.policies) + 1) + "|")
        for mu in res.values("mu_theta", group="grid", reference=reference, spring_stiffness=k):
            rows = res.select(
                res.policies[0], group="grid", reference=reference, spring_stiffness=k, mu_theta=mu
            )
            mark = " †" if rows and rows[0]["ood"] else ""
            cells = [
                format_ci(*res.cell(p, reference=reference, spring_stiffness=k, mu_theta=mu))
                for p in res.policies
            ]
            out.append(f"| {mu:g}{mark} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def markdown_reference_table(res: Results) -> str:
    lines = [
        "| reference | " + " | ".join(res.policies) + " |",
        "|---" * (len(res.policies) + 1) + "|",
    ]
    for ref in res.values("reference", group="grid"):
        cells = [format_ci(*res.cell(p, reference=ref, ood=False)) for p in res.policies]
        lines.append(f"| {ref} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def nominal_cell() -> dict[str, float]:
    """The grid cell of the nominal rig: its friction μΘ and spring stiffness k_s."""
    from exo_env import nominal_params

    nominal = nominal_params()
    return {k: nominal[k] for k in ("mu_theta", "spring_stiffness")}


def markdown_detail_table(res: Results, reference: str = "knee") -> str:
    """Every metric at the nominal rig's friction and spring (``nominal_cell``) for
    ``reference``."""
    metrics = [
        ("rmse", "RMSE (N)", 2),
        ("nrmse", "NRMSE", 3),
        ("max_error", "max \\|e\\| (N)", 1),
        ("lag_ms", "lag (ms)", 1),
        ("peak_ratio", "peak ratio", 3),
        ("overshoot", "overshoot (%)", 1),
        ("mean_abs_command", "mean \\|u\\| (rad/s)", 2),
        ("mean_abs_dcommand", "mean \\|Δu\\| (rad/s)", 3),
    ]
    peaks = sorted(k for r in res.rows for k in r if k.startswith("peak") and k[4:-6].isdigit())
    metrics[5:5] = [(k, f"peak {k[4:-6]} ratio", 3) for k in dict.fromkeys(peaks)]
    where = {"reference": reference, **nominal_cell()}
    lines = [
        "| policy | " + " | ".join(m[1] for m in metrics) + " |",
        "|---" * (len(metrics) + 1) + "|",
    ]
    for p in res.policies:
        if not res.select(p, group="grid", **where):
            continue
        cells = [format_ci(*res.cell(p, metric=m, **where), d) for m, _, d in metrics]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(data: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(data, indent=2, default=str) + "\n")
