"""The project's seed scheme: which seeds train, select, test and benchmark.

Seeding a batch with ``s`` seeds environment ``i`` with ``s + i`` (``exo_env.vector``). The four
uses below draw from disjoint blocks, so no condition used for model selection, testing or
benchmarking ever occurs in training:

- training run ``k`` (``agents.train --seed k``): environment ``i`` starts from
  ``k · TRAIN_SEED_STRIDE + i`` (``k < VALIDATION_SEED / TRAIN_SEED_STRIDE``);
- validation (model selection during training): ``VALIDATION_SEED + i``;
- the held-out randomised test set (``agents.evaluate``, ``exo-bench``): ``TEST_SEED + i``;
- the noise seeds of the benchmark's scenario grid: ``GRID_SEED + j``.
"""

from __future__ import annotations

TRAIN_SEED_STRIDE = 10_000
VALIDATION_SEED = 1_000_000_000
TEST_SEED = 2_000_000_000
GRID_SEED = 3_000_000_000
