r"""What TRL itself says: its version, the range this package is tested with, and ``GRPOConfig``'s defaults.

Chapter 16 states no TRL default, version or normalisation in its prose: it reads them from the installed TRL when
the book is built, through these helpers.

* :func:`trl_version`: the installed TRL's version; :func:`declared_trl_range`: the range of TRL versions this
  package declares (its ``llm`` extra, read from the installed package's metadata, i.e. ``pyproject.toml``), which
  CI tests at both ends.
* :func:`grpo_config_defaults`: the default of each ``GRPOConfig`` field, read from the dataclass's fields;
  :func:`resolved_config`: the values of a ``GRPOConfig`` built with nothing but an output directory, after TRL's
  ``__post_init__`` has filled in what depends on other settings (``steps_per_generation``,
  ``generation_batch_size``).
* :data:`EXPLICIT_SETTINGS`: the settings the library always passes to ``GRPOConfig`` itself, whatever TRL's
  default, because the library's formula depends on them or TRL has changed their default between releases;
  :func:`run_settings`: the values a trainer actually ran with, read back from it.
* :func:`sorts_micro_batches_by_length`: whether the installed TRL orders the answers of an optimizer step by
  completion length before it cuts them into micro-batches (newer releases of the range do, the oldest does not),
  which decides which answers share a micro-batch under gradient accumulation.
"""

from __future__ import annotations

import dataclasses
import inspect
import tempfile
from importlib import metadata

from packaging.requirements import Requirement
from trl import GRPOConfig, GRPOTrainer

#: The ``GRPOConfig`` settings chapter 16 reports (defaults, and the values of the runs).
REPORTED_SETTINGS = (
    "loss_type", "scale_rewards", "beta", "epsilon", "epsilon_high", "num_generations", "num_iterations",
    "steps_per_generation", "importance_sampling_level", "use_bias_correction_kl", "max_completion_length",
    "temperature",
)

#: Settings the library passes explicitly (never left to TRL's default), with the reason.
EXPLICIT_SETTINGS = {
    "loss_type": "picks the normalisation of the token losses; every function of this package names it",
    "scale_rewards": "picks the advantage (group std, batch std or none); named as loss_type is",
    "use_bias_correction_kl": "the library's formula multiplies the k3 term by the ratio (library_loss's kl_ratio); "
                              "TRL has changed this default between releases",
    "pad_to_multiple_of": "TRL changed its default inside the tested range (to 'auto', which pads to 128 tokens "
                          "with SDPA attention); the tiny model needs no padding",
    "max_completion_length": "the task's longest answer H, which the dr_grpo normalisation divides by",
}

#: The name of this package's distribution, whose metadata declares the TRL range.
DISTRIBUTION = "reinforce-edu"


def trl_version() -> str:
    """The installed TRL's version (``importlib.metadata``)."""
    return metadata.version("trl")


def declared_trl_range(distribution: str = DISTRIBUTION) -> str:
    """The TRL version range the package declares, e.g. ``">=1.14.2,<2"`` (from its installed metadata).

    Raises ``LookupError`` when the installed metadata has no ``trl`` requirement (a package installed without
    its ``pyproject.toml``).
    """
    for line in metadata.requires(distribution) or []:
        requirement = Requirement(line)
        if requirement.name == "trl":
            # the lower bound first: ">=1.14.2,<2"
            return ",".join(sorted((str(s) for s in requirement.specifier), key=lambda s: (s[0] != ">", s))) or "any"
    raise LookupError(f"the installed metadata of {distribution!r} declares no trl requirement")


def trl_in_declared_range() -> bool:
    """Whether the installed TRL lies in :func:`declared_trl_range`."""
    for line in metadata.requires(DISTRIBUTION) or []:
        requirement = Requirement(line)
        if requirement.name == "trl":
            return requirement.specifier.contains(trl_version(), prereleases=True)
    return False


def grpo_config_defaults(names=REPORTED_SETTINGS) -> dict:
    """The default of each named ``GRPOConfig`` field, read from the dataclass's fields (no instance built)."""
    fields = {f.name: f for f in dataclasses.fields(GRPOConfig)}
    unknown = [name for name in names if name not in fields]
    if unknown:
        raise ValueError(f"GRPOConfig of trl {trl_version()} has no field {unknown}")
    out = {}
    for name in names:
        field = fields[name]
        if field.default is not dataclasses.MISSING:
            out[name] = field.default
        elif field.default_factory is not dataclasses.MISSING:
            out[name] = field.default_factory()
        else:
            raise ValueError(f"GRPOConfig.{name} has no default")
    return out


def resolved_config(names=REPORTED_SETTINGS, **settings) -> dict:
    """The named values of a ``GRPOConfig`` built with only an output directory (and ``settings``), as TRL's
    ``__post_init__`` leaves them."""
    with tempfile.TemporaryDirectory() as directory:
        config = GRPOConfig(output_dir=directory, use_cpu=True, report_to="none", **settings)
    return {name: getattr(config, name) for name in names}


def run_settings(trainer) -> dict:
    """The settings a ``GRPOTrainer`` ran with, read back from it: :data:`REPORTED_SETTINGS` from its arguments, the
    batch sizes, and the clip range the trainer resolved (``epsilon_low``, ``epsilon_high``)."""
    args = trainer.args
    out = {name: getattr(args, name) for name in REPORTED_SETTINGS}
    for name in ("per_device_train_batch_size", "generation_batch_size", "gradient_accumulation_steps",
                 "pad_to_multiple_of"):
        out[name] = getattr(args, name)
    out["epsilon_low"], out["epsilon_high"] = float(trainer.epsilon_low), float(trainer.epsilon_high)
    out["prompts_per_batch"] = args.per_device_train_batch_size // args.num_generations
    return out


def sorts_micro_batches_by_length() -> bool:
    """Whether the installed ``GRPOTrainer`` orders the rows of each optimizer step by completion length before it
    cuts the generation batch into micro-batches (``permute_sequence_dict`` in its ``_prepare_inputs``), or only
    shuffles and cuts.  Read from TRL's source, because no setting controls it; with gradient accumulation it
    decides which answers share a micro-batch, and with them ``bnpo``'s update (chapter 17)."""
    return "permute_sequence_dict(" in inspect.getsource(GRPOTrainer._prepare_inputs)
