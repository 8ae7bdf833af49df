"""The allowed ranges of the algorithms' numeric hyperparameters: a value outside is refused
with a :class:`~agents.config.ConfigError` naming the key and the range before anything is
built, where stable-baselines3 would stop on an ``AssertionError`` deep in its constructor
(``batch_size`` 0, ``n_steps`` −3) or train into NaN (``gamma`` 2). The schedules
(``learning_rate``, ``clip_range``) are checked by :mod:`agents.schedules`. Also the
``policy_kwargs`` entries that take a class: ``activation_fn`` and ``optimizer_class`` by name
(``ReLU`` or ``nn.ReLU``, ``RMSprop``, as rl-baselines3-zoo writes them: :func:`policy_class`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agents.config import ConfigError


@dataclass(frozen=True)
class Range:
    """An interval of allowed values; ``open_low``/``open_high`` leave the bound out."""

    low: float
    high: float = math.inf
    integer: bool = False
    open_low: bool = False
    open_high: bool = False
    #: Other values allowed beside the interval (SAC's ``"auto"`` entropy, PPO's ``None``
    #: target_kl); one ending in ``_`` takes a positive number after it (``"auto_0.1"``).
    also: tuple[Any, ...] = ()

    def allows(self, value: Any) -> bool:
        if any(value == other and type(value) is type(other) for other in self.also):
            return True
        if isinstance(value, str) and any(
            isinstance(o, str) and o.endswith("_") and value.startswith(o) for o in self.also
        ):
            start = _number(value.partition("_")[2])
            return start is not None and start > 0
        number = _number(value) if not isinstance(value, str) else None
        if number is None or (self.integer and not isinstance(value, int)):
            return False
        above = number > self.low if self.open_low else number >= self.low
        below = number < self.high if self.open_high else number <= self.high
        return above and below

    def text(self) -> str:
        kind = "an integer" if self.integer else "a number"
        if self.high == math.inf:
            interval = f"{'above' if self.open_low else 'of at least'} {self.low:g}"
        else:
            interval = (
                f"in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.open_high else ']'}"
            )
        others = [
            "null" if o is None else f"'{o}<positive number>'" if str(o).endswith("_") else f"{o!r}"
            for o in self.also
        ]
        return f"{kind} {interval}" + "".join(f" or {o}" for o in others)


def _number(value: Any) -> float | None:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


UNIT = Range(0.0, 1.0)
POSITIVE = Range(0.0, open_low=True)
NON_NEGATIVE = Range(0.0)

#: The ranges of every algorithm, by hyperparameter (an algorithm's constructor takes only its
#: own; :func:`agents.config.check_key` refuses the others).
RANGES: dict[str, Range] = {
    "gamma": Range(0.0, 1.0, open_low=True),
    "gae_lambda": UNIT,
    "tau": Range(0.0, 1.0, open_low=True),
    "n_epochs": Range(1, integer=True),
    "n_steps": Range(2, integer=True),
    "buffer_size": Range(1, integer=True),
    "learning_starts": Range(0, integer=True),
    "gradient_steps": Range(-1, integer=True),
    "policy_delay": Range(1, integer=True),
    "sde_sample_freq": Range(-1, integer=True),
    "vf_coef": NON_NEGATIVE,
    "max_grad_norm": POSITIVE,
    "target_policy_noise": NON_NEGATIVE,
    "target_noise_clip": NON_NEGATIVE,
    "target_kl": Range(0.0, open_low=True, also=(None,)),
    "action_noise_std": NON_NEGATIVE,
}
#: Where an algorithm's range differs: PPO's minibatches need two samples (SB3 asserts it), SAC's
#: entropy coefficient may be learned (``"auto"``, ``"auto_<start>"``).
ALGORITHM_RANGES: dict[str, dict[str, Range]] = {
    "ppo": {"batch_size": Range(2, integer=True), "ent_coef": NON_NEGATIVE},
    "sac": {
        "batch_size": Range(1, integer=True),
        "ent_coef": Range(0.0, also=("auto", "auto_")),
    },
    "td3": {"batch_size": Range(1, integer=True)},
}


def check_ranges(algo: str, hyperparams: Mapping[str, Any]) -> None:
    """:class:`ConfigError` for the first numeric hyperparameter of ``hyperparams`` (a run of
    ``algo``) outside its range, naming the key, the range and the value, and for a
    ``policy_kwargs`` class that cannot be named (:func:`policy_classes`)."""
    ranges = {**RANGES, **ALGORITHM_RANGES.get(algo, {})}
    for name, value in hyperparams.items():
        allowed = ranges.get(name)
        if allowed is not None and not allowed.allows(value):
            raise ConfigError(f"hyperparams.{name} must be {allowed.text()}, got {value!r}")
    policy_kwargs = hyperparams.get("policy_kwargs")
    if isinstance(policy_kwargs, Mapping):
        policy_classes(policy_kwargs)


#: The ``policy_kwargs`` entries that take a class, by key: the module the class comes from,
#: the prefixes its name may carry (rl-baselines3-zoo writes ``nn.ReLU``) and the classes allowed.
#: ``agents.export`` runs ReLU, Tanh and Identity activations in Rust and refuses the others.
POLICY_CLASSES: dict[str, tuple[str, tuple[str, ...], tuple[str, ...]]] = {
    "activation_fn": (
        "torch.nn",
        ("torch.nn.", "nn."),
        (
            "ReLU", "Tanh", "Identity", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus",
            "Mish", "SELU", "CELU", "Hardtanh", "ReLU6", "Hardswish", "Hardsigmoid", "Softsign",
            "Tanhshrink", "LogSigmoid", "PReLU", "RReLU",
        ),
    ),
    "optimizer_class": (
        "torch.optim",
        ("torch.optim.", "optim.", "th.optim."),
        ("Adam", "AdamW", "SGD", "RMSprop", "Adagrad", "Adamax", "NAdam", "RAdam"),
    ),
}  # fmt: skip
#: The ``policy_kwargs`` entries that take a class no config can name.
PYTHON_ONLY = ("features_extractor_class",)


def policy_class(key: str, value: Any) -> Any:
    """The class the ``policy_kwargs`` entry ``key`` (of :data:`POLICY_CLASSES`) names with
    ``value`` (``"ReLU"``, ``"nn.ReLU"``, ``"torch.nn.ReLU"``; an allowed class is returned as
    it is); :class:`ConfigError` naming the allowed classes for anything else."""
    import importlib

    from agents.config import did_you_mean

    module_name, prefixes, names = POLICY_CLASSES[key]
    module = importlib.import_module(module_name)
    classes = {name: getattr(module, name) for name in names}
    if isinstance(value, type) and value in classes.values():
        return value
    name = value
    if isinstance(name, str):
        for prefix in prefixes:
            name = name.removeprefix(prefix)
    if not isinstance(name, str) or name not in classes:
        hint = did_you_mean(name, names) if isinstance(name, str) else ""
        raise ConfigError(
            f"hyperparams.policy_kwargs.{key} must name a {module_name} class, got "
            f"{value!r}{hint}; allowed: {', '.join(names)} (also as {prefixes[-1]}{names[0]} or "
            f"{prefixes[0]}{names[0]})"
        )
    return classes[name]


def policy_classes(policy_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` with each entry of :data:`POLICY_CLASSES` turned into its class;
    :class:`ConfigError` for a bad name or for an entry of :data:`PYTHON_ONLY`."""
    for key in PYTHON_ONLY:
        if key in policy_kwargs and not isinstance(policy_kwargs[key], type):
            raise ConfigError(
                f"hyperparams.policy_kwargs.{key} takes a Python class, which a config cannot "
                f"name (got {policy_kwargs[key]!r}); leave it out for SB3's default"
            )
    return {k: policy_class(k, v) if k in POLICY_CLASSES else v for k, v in policy_kwargs.items()}
