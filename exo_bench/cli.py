"""exo-bench: force tracking and robustness of classical controllers and RL agents.

    exo-bench                                      # the default benchmark (make bench)
    exo-bench --policy baseline:dob_ffpd --policy mine=sb3:runs/x/best_model.zip
    exo-bench --grid my_grid.yml --seeds 5 --name friction-study
    python -m exo_bench --mu-theta 0.2 0.56 1.2 --stiffness 1e4 --references knee --heldout 0

Every policy runs on the same conditions with the same noise seeds (a paired comparison), all
conditions of a policy stepped as one batch in Rust. Writes ``results/<name>/``: ``results.csv``
(one row per policy × condition × seed), ``metadata.json``, ``report.md`` and the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from exo_bench import plots, preflight, report
from exo_bench.grid import Grid
from exo_bench.harness import BenchError, Condition, Policy, forward_fingerprint
from exo_bench.metrics import nan_to_none
from exo_bench.policies import REFERENCE_POLICY, as_policy, load_policy
from exo_env import rig_names, rig_params, training_ranges
from exo_env.seeds import GRID_SEED, TEST_SEED

#: The default set: the five classical presets, the adaptive ones, the FFPD family tuned for the
#: whole range of rigs (``*_robust``), the oracles (not deployable: the reference for perfect
#: model knowledge) and the shipped agents.
DEFAULT_POLICIES = (
    "baseline:p",
    "baseline:pd",
    "baseline:pid_pid",
    "baseline:ffpd",
    "baseline:dob_ffpd",
    "baseline:ffpd_adaptive",
    "baseline:dob_ffpd_adaptive",
    "baseline:ffpd_robust",
    "baseline:dob_ffpd_robust",
    "baseline:ffpd_adaptive_robust",
    "baseline:dob_ffpd_adaptive_robust",
    "baseline:ffpd_oracle",
    "baseline:dob_ffpd_oracle",
    "baseline:dob_ffpd_oracle_robust",
    "pretrained:residual_ppo",
    "pretrained:residual_ppo_adaptive",
    "pretrained:pure_ppo",
)


#: The FFPD family of :data:`DEFAULT_POLICIES` tuned for the whole range of rigs, whose versions
#: tuned for a named rig (``<preset>_<rig>``, ``python -m baselines.tune --robust --rig``) the
#: default set adds on that rig.
RIG_TUNED_FAMILY = ("ffpd", "dob_ffpd", "ffpd_adaptive", "dob_ffpd_adaptive")


def default_policies(rig: str = "nominal") -> tuple[str, ...]:
    """The default set on the named rig ``rig``: :data:`DEFAULT_POLICIES`, and on a rig of
    :data:`baselines.TUNED_RIGS` the FFPD family's presets tuned for it, after the ``_robust``
    ones (the classical side's best shot on that rig: an engineer who has it tunes for it)."""
    from baselines import TUNED_RIGS

    if rig not in TUNED_RIGS:
        return DEFAULT_POLICIES
    tuned = tuple(f"baseline:{family}_{rig}" for family in RIG_TUNED_FAMILY)
    at = DEFAULT_POLICIES.index("baseline:dob_ffpd_adaptive_robust") + 1
    return DEFAULT_POLICIES[:at] + tuned + DEFAULT_POLICIES[at:]


#: The checkout the package runs from.
CHECKOUT = Path(__file__).resolve().parent.parent


def _git_commit(root: Path = CHECKOUT) -> dict[str, Any]:
    """The checkout's commit, and whether anything tracked outside ``docs/`` differs from it."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        # Changes to the documentation (where the committed runs write) do not change a run.
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)docs"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return {"commit": commit, "dirty": bool(dirty)}
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy

    import exo_env

    out = {
        "exo_env": exo_env.__version__,
        "numpy": numpy.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }
    for name in ("stable_baselines3", "torch"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = module.__version__
    return out


def trace_indices(conditions: Sequence[Condition]) -> list[int]:
    """Conditions whose traces are kept: the first knee-gait grid condition, the one at the
    nominal friction and stiffness first when the grid has it (the paper's Figures 10, 14, 17
    are at the nominal rig)."""
    from exo_env import nominal_params

    nominal = nominal_params()
    knee = [i for i, c in enumerate(conditions) if c.group == "grid" and c.reference == "knee"]
    at_nominal = [
        i
        for i in knee
        if conditions[i].mu_theta == nominal["mu_theta"]
        and conditions[i].spring_stiffness == nominal["spring_stiffness"]
    ]
    return (at_nominal or knee)[:1]


def run_benchmark(
    specs: Sequence[Any],
    grid: Grid,
    out: Path,
    progress: bool = True,
    figures: bool = True,
    backend: str = "local",
    chunk: int | None = None,
    address: str | None = None,
) -> dict[str, Any]:
    """Runs every policy on the grid and writes the run's files into ``out``.

    ``backend`` ``"ray"`` spreads the batches (per policy, ``chunk`` conditions each; all by
    default) over Ray workers (a cluster at ``address``, or an embedded local Ray); the CSV is
    the same as the local backend's with the same ``chunk``.

    ``specs`` are policy specs (``baseline:dob_ffpd``, ``python:my_ctl.py:MyPolicy``, ...) or
    policies themselves: a :class:`~exo_bench.harness.Policy`, an object or class with SB3's
    ``predict``, or a function of the observation batch (see
    :func:`exo_bench.policies.as_policy`), which run on the local backend.

    ``out`` must take files and a Ray ``address`` must answer
    (:mod:`exo_bench.preflight`): both are checked before any policy runs.

    Returns the metadata (with ``summary``, the per-policy aggregates).
    """
    preflight.writable_folder(out, "output folder")
    if backend == "ray" and address:
        preflight.ray_address(address)
    started = time.perf_counter()
    # The code the run uses, read before it writes anything.
    git = _git_commit()
    specs_given = list(specs)
    policies = [as_policy(s) for s in specs]
    if backend == "ray" and not all(isinstance(s, str) for s in specs):
        raise BenchError(
            "the ray backend loads each policy from its spec in the workers: give specs "
            "(python:FILE_OR_MODULE:ATTR for your own) instead of policy objects"
        )
    bases = residual_bases(policies)
    specs = [s if isinstance(s, str) else p.spec for s, p in zip(specs, policies, strict=True)]
    for spec in dict.fromkeys(bases.values()):
        if spec not in [p.spec for p in policies]:
            policies.append(load_policy(spec))
            specs.append(spec)
    labels = [p.label for p in policies]
    if len(set(labels)) != len(labels):
        raise BenchError(f"policy labels must differ, got {labels}; name them with LABEL=SPEC")
    conditions = grid.conditions()
    keep = trace_indices(conditions)
    from exo_env import BowdenForceEnv

    horizon = max(BowdenForceEnv(reference=r).max_steps for r in {c.reference for c in conditions})
    out.mkdir(parents=True, exist_ok=True)
    from tqdm.auto import tqdm

    from exo_bench import backends

    n_chunks = len(backends.chunks(len(conditions), chunk))
    bar = tqdm(
        total=horizon * len(policies) * n_chunks,
        desc="exo-bench",
        unit="step",
        disable=not progress,
        file=sys.stderr,
        mininterval=0.2 if sys.stderr.isatty() else 10.0,  # a log file gets a few lines
    )
    try:
        rows, kept, timing = backends.evaluate(
            specs, policies, conditions, keep[:1], backend, chunk, address, bar, horizon
        )
    finally:
        bar.close()
    traces = {label: t[keep[0]] for label, t in kept.items() if keep and keep[0] in t}

    reference_label = next((p.label for p in policies if p.spec == REFERENCE_POLICY), None)
    by_spec = {p.spec: p.label for p in policies}
    base_labels = {p.label: by_spec[bases[p.label]] for p in policies if p.label in bases}
    res = report.Results(rows, reference_label)
    report.write_csv(rows, out / "results.csv")
    figure_names = []
    if figures:
        plots.figure_robustness(res, out / "robustness.png")
        plots.figure_heatmap(res, out / "improvement_heatmap.png")
        if keep:
            c = conditions[keep[0]]
            plots.figure_traces(
                traces,
                out / "knee_traces.png",
                f"Knee gait, μΘ = {c.mu_theta:g}, k_s = {c.spring_stiffness:g} N/m, "
                f"noise seed {c.seed}",
            )
        figure_names = [p.name for p in sorted(out.glob("*.png"))]
    wall = time.perf_counter() - started
    meta = {
        "policies": [
            {
                "label": p.label,
                "spec": p.spec,
                "kind": p.kind,
                "env_id": p.env_id,
                "env_kwargs": dict(p.env_kwargs),
                "forward_fingerprint": forward_fingerprint(p),
                **p.info,
            }
            for p in policies
        ],
        "reference_policy": reference_label,
        "residual_bases": base_labels,
        "best_deployable_policy": res.best_label,
        "grid": grid.as_dict(),
        "request": {"policies": [str(s) for s in specs_given], "grid": grid.as_dict()},
        "seeds": {
            "grid": f"noise seeds {GRID_SEED} + j, j < {grid.seeds}",
            "heldout": f"episodes seeded {TEST_SEED} + i, i < {grid.heldout}",
        },
        "conditions": len(conditions),
        "episodes": len(rows),
        "wall_time_s": round(wall, 2),
        "policy_wall_time_s": timing,
        "backend": backend,
        "chunk": chunk,
        "versions": _versions(),
        "git": git,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "figures": figure_names,
    }
    summary = res.summary()
    meta["summary"] = [{k: _jsonable(v) for k, v in e.items()} for e in summary]
    report.write_json(meta, out / "metadata.json")
    (out / "report.md").write_text(render_report(res, meta, figure_names))
    return meta


def residual_bases(policies: Sequence[Policy]) -> dict[str, str]:
    """For every residual agent, the spec of its base preset (``baseline:NAME``); an agent whose
    base runs with changed settings (``base_settings``) has no preset to compare with."""
    from exo_env import env_specs

    default = next(s["default"] for s in env_specs() if s["name"] == "base")
    out = {}
    for p in policies:
        if p.kind != "residual RL" or p.env_kwargs.get("base_settings"):
            continue
        out[p.label] = f"baseline:{p.env_kwargs.get('base', default)}"
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple):
        return [nan_to_none(x) for x in v]
    return nan_to_none(v)


def render_report(res: report.Results, meta: dict[str, Any], figures: Sequence[str]) -> str:
    grid = meta["grid"]
    ref = meta["reference_policy"] or "–"
    ranges = training_ranges()
    mu, ks = ranges["mu_theta"], ranges["spring_stiffness"]
    rig = grid.get("rig", "nominal")
    rig_ood = not Grid(rig=rig).rig_in_distribution()
    overrides = ", ".join(f"`{k}` = {v:g}" for k, v in rig_params(rig).items())
    rig_words = f"at the `{rig}` rig's: {overrides}, the rest nominal" if overrides else "nominal"
    parts = [
        "# exo-bench report",
        "",
        f"{len(meta['policies'])} policies × {meta['conditions']} conditions "
        f"({meta['episodes']} episodes) in {meta['wall_time_s']:.0f} s; commit "
        f"`{(meta['git']['commit'] or 'unknown')[:12]}`"
        + (" (uncommitted changes outside docs/)" if meta["git"]["dirty"] else "")
        + ". Files: `results.csv` (one row per policy × condition × seed), `metadata.json`.",
        "",
        f"Grid: μΘ ∈ {grid['mu_theta']}, k_s ∈ {grid['spring_stiffness']} N/m, references "
        f"{grid['references']}, {grid['seeds']} noise seeds each (every other parameter "
        f"{rig_words}); held-out set: {grid['heldout']} randomised knee-gait episodes (every "
        "parameter drawn from the training ranges, seeds never used in training). Conditions "
        f"with μΘ or k_s outside the training ranges (μΘ ∈ [{mu[0]}, {mu[1]}], k_s ∈ "
        f"[{ks[0]:g}, {ks[1]:g}] N/m) are out of distribution (OOD, †)"
        + (
            f"; so is every condition on the `{rig}` rig, which sets parameters the training "
            "ranges hold fixed."
            if rig_ood
            else "."
        ),
        "",
        "## Headline",
        "",
        report.markdown_headline(res),
        "",
        "## Summary",
        "",
        "Mean ± 95 % confidence interval: over episodes for the held-out set, over noise seeds "
        f"(of the mean across conditions) for the grid. Δ is the paired difference to {ref} "
        f"and to {meta['best_deployable_policy'] or '–'}, the best deployable classical policy "
        "on the held-out set (oracles know the episode's true plant and are not deployable), "
        "on the same conditions and seeds.",
        "",
        report.markdown_summary(res),
        "",
    ]
    if meta.get("residual_bases"):
        parts += [
            "## Residual agents against their own base",
            "",
            "In each in-distribution grid cell, the paired difference of force RMSE over noise "
            "seeds (agent − its base controller, the preset its environment adds the residual "
            "to); a cell counts as significantly worse (better) when the 95 % Student-t interval "
            "lies wholly above (below) zero.",
            "",
            report.markdown_against_base(res, meta["residual_bases"]),
            "",
            "On the held-out set, episode by episode (agent − its base, the same episodes; "
            "`exo-evaluate AGENT --against BASE` for other episodes):",
            "",
            report.markdown_heldout_against_base(res, meta["residual_bases"]),
            "",
        ]
    parts += [
        "## Robustness to friction",
        "",
    ]
    if "robustness.png" in figures:
        parts += ["![robustness](robustness.png)", ""]
    parts += [report.markdown_friction_tables(res), ""]
    if "improvement_heatmap.png" in figures:
        parts += [
            "## Improvement over the reference",
            "",
            "![heatmap](improvement_heatmap.png)",
            "",
        ]
    parts += [
        "## By reference (in-distribution grid conditions)",
        "",
        "Force RMSE (N), mean ± 95 % CI over noise seeds.",
        "",
        report.markdown_reference_table(res),
        "",
        "## Every metric at the nominal rig (knee, μΘ = {mu_theta:g}, k_s = {spring_stiffness:g} "
        "N/m)".format(**report.nominal_cell()),
        "",
        "Definitions in `exo_bench/metrics.py` and docs/benchmark.md: NRMSE is RMSE over the "
        "reference's RMS; lag by cross-correlation (positive: the force lags); peak ratio is "
        "the response peak over the reference peak, both above the reference's minimum; "
        "overshoot in % of the peak height; u the applied servo command.",
        "",
        report.markdown_detail_table(res),
        "",
    ]
    if "knee_traces.png" in figures:
        parts += ["## Knee-gait tracking", "", "![traces](knee_traces.png)", ""]
    parts += [
        "## Policies",
        "",
        "| label | spec | kind | environment | wall time (s) |",
        "|---|---|---|---|---|",
    ]
    for p in meta["policies"]:
        parts.append(
            f"| {p['label']} | `{p['spec']}` | {p['kind']} | `{p['env_id']}` "
            f"{p['env_kwargs'] or ''} | {meta['policy_wall_time_s'][p['label']]:.1f} |"
        )
    parts.append("")
    return "\n".join(parts)


#: The opening of docs/benchmark.md: what is measured and how.
DOC_HEADER = Path(__file__).with_name("doc_header.md")


def write_doc(out: Path, doc: Path) -> None:
    """The run's report as a documentation page ``doc`` (figure links made relative to it)."""
    text = (out / "report.md").read_text()
    rel = os.path.relpath(out, doc.parent)
    body = text.split("\n", 1)[1]
    for name in (p.name for p in out.glob("*.png")):
        body = body.replace(f"]({name})", f"]({rel}/{name})")
    doc.write_text(DOC_HEADER.read_text() + "\n## The committed run\n" + body)


def _floats(name: str):
    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} takes numbers, got {text!r}") from None

    return parse


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="exo-bench",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    p.add_argument(
        "--policy",
        action="append",
        metavar="[LABEL=]SPEC",
        help="baseline:PRESET, sb3:PATH, rust:DIR or pretrained:NAME (repeat; default: the five "
        "presets, their adaptive and robust versions, on a named rig with presets tuned for it "
        "the FFPD family's, the oracles and the shipped agents)",
    )
    p.add_argument(
        "--grid",
        type=Path,
        help="grid YAML (fields: mu_theta, spring_stiffness, references, seeds, heldout, rig)",
    )
    p.add_argument("--mu-theta", nargs="+", type=_floats("--mu-theta"), metavar="MU")
    p.add_argument("--stiffness", nargs="+", type=_floats("--stiffness"), metavar="K")
    p.add_argument("--references", nargs="+", metavar="NAME")
    p.add_argument("--seeds", type=int, help="noise seeds per grid condition")
    p.add_argument("--heldout", type=int, help="held-out randomised episodes (0: none)")
    p.add_argument(
        "--rig",
        choices=rig_names(),
        help="run every condition on this named rig (exo_env.rig_params) instead of the "
        "nominal one",
    )
    p.add_argument(
        "--name",
        default="default",
        help="run name: results/<name>/ (a run of other policies or another grid there is kept "
        "unless --overwrite)",
    )
    p.add_argument("--out", type=Path, help="output folder (overrides --name; replaced if there)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a run of other policies or another grid in results/<name>/",
    )
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the batches run (ray: spread over Ray workers)",
    )
    p.add_argument(
        "--chunk", type=int, metavar="N", help="conditions per batch (default: all of a policy's)"
    )
    p.add_argument("--address", help="Ray cluster address for --backend ray")
    p.add_argument("--doc", type=Path, help="also write the report as this documentation page")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    return p


def keep_other_run(out: Path, specs: Sequence[str], grid: Grid) -> None:
    """Refuses to replace a run in ``out`` that had other policies or another grid."""
    try:
        recorded = json.loads((out / "metadata.json").read_text()).get("request")
    except (OSError, ValueError):
        return
    if recorded is None or recorded == {"policies": list(specs), "grid": grid.as_dict()}:
        return
    raise BenchError(
        f"{out} holds a run of other policies or another grid; name this one with "
        f"--name NAME (results/NAME/) or --out DIR, or replace that run with --overwrite"
    )


def _one_torch_thread() -> None:
    """Learned policies' forward passes on one thread (the batch is small per call); without
    torch installed there are none to run."""
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


def main(argv: Sequence[str] | None = None) -> None:
    p = parser()
    args = p.parse_args(argv)
    if args.chunk is not None and args.chunk < 1:
        p.error(f"--chunk must be at least 1 (conditions per batch), got {args.chunk}")
    if args.address and args.backend != "ray":
        p.error("--address is the Ray cluster of --backend ray; add --backend ray")
    overrides = {
        k: v
        for k, v in {
            "mu_theta": args.mu_theta,
            "spring_stiffness": args.stiffness,
            "references": args.references,
            "seeds": args.seeds,
            "heldout": args.heldout,
            "rig": args.rig,
        }.items()
        if v is not None
    }
    try:
        grid = Grid.from_yaml(args.grid, **overrides) if args.grid else Grid.from_dict(overrides)
        _one_torch_thread()
        out = args.out or Path("results") / args.name
        # Before anything runs: a run that cannot be written, or a cluster that never
        # answers, is found out now rather than at the end.
        preflight.writable_folder(out, "--out")
        if args.doc:
            preflight.writable_folder(args.doc.parent, "the folder of --doc")
        if args.address:
            preflight.ray_address(args.address)
        specs = args.policy or default_policies(grid.rig)
        if args.out is None and not args.overwrite:
            keep_other_run(out, specs, grid)
        meta = run_benchmark(
            specs,
            grid,
            out,
            progress=not args.no_progress,
            figures=not args.no_figures,
            backend=args.backend,
            chunk=args.chunk,
            address=args.address,
        )
    except BenchError as err:
        p.error(str(err))
    if args.doc:
        write_doc(out, args.doc)
    res_text = (out / "report.md").read_text()
    summary = res_text.split("## Summary", 1)[1].split("## Robustness", 1)[0].strip()
    print(summary.split("\n\n", 1)[1] if "\n\n" in summary else summary)
    print(
        f"\n{meta['episodes']} episodes in {meta['wall_time_s']:.0f} s; report: {out / 'report.md'}"
    )


if __name__ == "__main__":
    main()
