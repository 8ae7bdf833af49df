"""The validation evaluation during training: return, force RMSE and max |error| in newtons.

:class:`ValidationCallback` is stable-baselines3's ``EvalCallback`` (model selection by mean
return, ``best_model.zip``) that also reads each evaluation episode's tracking error from the
step infos (``force`` and ``force_ref``, in newtons, as the benchmark does:
:func:`exo_bench.metrics.rmse` and :func:`exo_bench.metrics.max_abs_error` of the episode). It
logs, beside ``eval/mean_reward``:

- ``eval/rmse_N``: the mean over the evaluation's episodes of each episode's force RMSE (N);
- ``eval/max_error_N``: the mean over its episodes of each episode's max |F − F_ref| (N);

and writes them into ``eval/evaluations.npz`` as ``rmse`` and ``max_error``, one row per
evaluation and one column per episode, like ``results`` (the arrays ``timesteps``,
``results`` and ``ep_lengths`` are SB3's, unchanged). Rows of evaluations made before these
were recorded (a run resumed from an older one) are NaN.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from exo_bench.metrics import max_abs_error, rmse

#: The arrays of ``evaluations.npz`` this callback adds to SB3's, with their tensorboard tags.
ERROR_LOGS = {"rmse": "eval/rmse_N", "max_error": "eval/max_error_N"}


class ValidationCallback(EvalCallback):
    """``EvalCallback`` that also logs the evaluation episodes' force RMSE and max |error|."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.evaluations_errors: dict[str, list[list[float]]] = {k: [] for k in ERROR_LOGS}
        self._episode_errors: dict[str, list[float]] = {k: [] for k in ERROR_LOGS}
        self._traces: dict[int, tuple[list[float], list[float]]] = {}

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self._episode_errors = {k: [] for k in ERROR_LOGS}
            self._traces = {}
        continue_training = super()._on_step()
        if due and self.log_path is not None:
            for key, values in self._episode_errors.items():
                self.evaluations_errors[key].append(values)
            self._save_log()
        return continue_training

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        info = locals_["info"]
        if "force" not in info or "force_ref" not in info:
            return
        ref, force = self._traces.setdefault(int(locals_["i"]), ([], []))
        ref.append(float(info["force_ref"]))
        force.append(float(info["force"]))
        if not locals_["done"]:
            return
        del self._traces[int(locals_["i"])]
        self._episode_errors["rmse"].append(rmse(np.array(ref), np.array(force)))
        self._episode_errors["max_error"].append(max_abs_error(np.array(ref), np.array(force)))
        if len(self._episode_errors["rmse"]) == self.n_eval_episodes:
            # The evaluation's last episode: recorded before EvalCallback dumps its log.
            for key, tag in ERROR_LOGS.items():
                self.logger.record(tag, float(np.mean(self._episode_errors[key])))

    def _save_log(self) -> None:
        """``evaluations.npz`` with SB3's arrays and the error arrays, written atomically."""
        from agents.checkpoints import atomic_write

        if self.log_path is None:
            return
        arrays: dict[str, Any] = {
            "timesteps": np.array(self.evaluations_timesteps),
            "results": np.array(self.evaluations_results),
            "ep_lengths": np.array(self.evaluations_length),
        }
        if self.evaluations_successes:
            arrays["successes"] = np.array(self.evaluations_successes)
        width = arrays["results"].shape[1:]
        for key, rows in self.evaluations_errors.items():
            arrays[key] = np.array(
                [row if len(row) else np.full(width, np.nan) for row in rows], dtype=np.float64
            )

        def write(path: Path) -> None:
            with path.open("wb") as f:
                np.savez(f, **arrays)

        atomic_write(Path(self.log_path).with_suffix(".npz"), write)

    def continue_log(self, steps: int) -> None:
        """Starts the log from the run's earlier evaluations (up to ``steps``), as a resumed
        run continues them; an older log without the error arrays gets NaN rows."""
        if self.log_path is None:
            return
        log = Path(self.log_path).with_suffix(".npz")
        if not log.is_file():
            return
        data = np.load(log)
        keep = data["timesteps"] <= steps
        self.evaluations_timesteps = [int(t) for t in data["timesteps"][keep]]
        self.evaluations_results = [list(r) for r in data["results"][keep]]
        self.evaluations_length = [list(n) for n in data["ep_lengths"][keep]]
        for key in ERROR_LOGS:
            rows = data[key] if key in data and len(data[key]) == len(keep) else None
            self.evaluations_errors[key] = (
                [list(r) for r in rows[keep]]
                if rows is not None
                else [[] for _ in range(keep.sum())]
            )
        if self.evaluations_results:
            self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))
