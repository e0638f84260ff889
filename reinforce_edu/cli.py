"""The ``reinforce-edu`` command line (also ``python -m reinforce_edu``).

``reinforce-edu train`` trains a policy on a named world, shows progress, and
prints the learned policy as arrows on the grid with its exact expected return
next to the optimum from value iteration::

    reinforce-edu train --world figure1
    reinforce-edu train --world figure1-slippery --baseline rloo --plot curve.png
    reinforce-edu train --world figure1 --trainer notes --episodes 10000
    reinforce-edu train --world FrozenLake-v1 --backend vector

Options left out take the world's recommended settings
(:func:`reinforce_edu.trainer.recommended_config`); the settings used are printed.

``reinforce-edu grade ...`` is the grader's subcommand, configured by
:func:`reinforce_edu.grading.cli.configure`.

Each subcommand imports what it needs when it is parsed, and nothing before: ``reinforce-edu grade`` loads the
grading package only (no torch, no gymnasium: ``tests/test_cli.py`` checks ``sys.modules``), ``reinforce-edu
train`` the trainers.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Callable, Sequence

import numpy as np

TRAINERS = ("batched", "notes")


def argument_type(
    convert: Callable[[str], Any],
    check: Callable[[Any], bool],
    rule: str,
    *,
    unparsed: str | None = None,
    shown: Callable[[str, Any], Any] = lambda text, value: text,
) -> Callable[[str], Any]:
    """An argparse ``type=``: ``convert`` the text, then require ``check``; else an error naming the rule.

    Parameters
    ----------
    convert : callable
        Text to value; a ``ValueError`` means the text is not of the right kind.
    check : callable
        The rule the converted value must satisfy.
    rule : str
        The rule in words, after "must" (``"be a positive integer"``, ``"lie in [0, 1]"``).
    unparsed : str, optional
        What the text must be when ``convert`` fails (default ``rule``), e.g. ``"be a number"``.
    shown : callable, optional
        ``shown(text, value)`` is what the message shows after "got" when ``check`` fails (default the text).

    The messages are ``"must <unparsed>, got '<text>'"`` and ``"must <rule>, got <shown>"``
    (argparse adds the option's name).
    """
    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must {unparsed or rule}, got {text!r}") from None
        if not check(value):
            raise argparse.ArgumentTypeError(f"must {rule}, got {shown(text, value)}")
        return value

    return parse


def _sizes(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split(",") if part.strip())


def _value(text: str, value: Any) -> Any:
    return value


_positive_int = argument_type(int, lambda v: v >= 1, "be a positive integer", shown=_value)
_non_negative_int = argument_type(int, lambda v: v >= 0, "be a non-negative integer", shown=_value)
_positive_float = argument_type(float, lambda v: math.isfinite(v) and v > 0, "be a finite positive number",
                                unparsed="be a number")
_non_negative_float = argument_type(float, lambda v: math.isfinite(v) and v >= 0, "be a finite non-negative number",
                                    unparsed="be a number")
_unit_float = argument_type(float, lambda v: 0.0 <= v <= 1.0, "lie in [0, 1]", unparsed="be a number")
_hidden_sizes = argument_type(_sizes, lambda v: bool(v) and min(v) >= 1,
                              "be comma-separated positive integers such as 32 or 64,64",
                              shown=lambda text, value: repr(text))


def configure_train(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of the ``train`` subcommand (this imports the trainers, hence torch)."""
    from .baselines import BASELINES  # `train`'s choices, here: `reinforce-edu grade` loads no world (nor scipy)
    from .gym_training import BACKENDS, DEFAULT_BACKEND  # the trainers need torch: only `train` imports them
    from .policy_models import POLICY_KINDS  # torch, as above
    from .worlds import WORLD_NAMES  # as BASELINES

    parser.description = (
        "Train a softmax policy with REINFORCE on a named world, print it as arrows on the grid, and compare its "
        "exact expected return with the optimum from value iteration. Options left out take the world's "
        "recommended settings."
    )
    parser.add_argument("--world", default="figure1", choices=WORLD_NAMES, help="where to train (default figure1)")
    parser.add_argument("--trainer", default="batched", choices=TRAINERS,
                        help="batched: many episodes per update (fast); notes: the notes' one-episode loop")
    parser.add_argument("--updates", type=_positive_int, help="number of gradient steps (batched trainer)")
    parser.add_argument("--episodes-per-update", type=_positive_int,
                        help="episodes sampled per update (batched trainer)")
    parser.add_argument("--episodes", type=_positive_int, help="number of episodes of the notes' loop (default 10000)")
    parser.add_argument("--lr", type=_positive_float, help="Adam learning rate")
    parser.add_argument("--gamma", type=_unit_float, help="training discount (default 0.99)")
    parser.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (default 0)")
    parser.add_argument("--baseline", choices=BASELINES, help="baseline subtracted from the returns")
    parser.add_argument("--group-size", type=_positive_int, help="group size of the rloo baseline")
    parser.add_argument("--full-return", action="store_true", help="weight every step by G_0 instead of G_t")
    parser.add_argument("--gamma-t", action="store_true", help="multiply step t's weight by gamma^t")
    parser.add_argument("--normalize", action="store_true", help="standardise the weights over each batch")
    parser.add_argument("--entropy", type=_non_negative_float, help="entropy bonus coefficient")
    parser.add_argument("--max-grad-norm", type=_positive_float, help="clip the gradient norm")
    parser.add_argument("--model", choices=POLICY_KINDS, help="policy model: the notes' network or a logits table")
    parser.add_argument("--hidden", type=_hidden_sizes, help="hidden layer widths of the network, e.g. 32 or 64,64")
    parser.add_argument("--max-steps", type=_positive_int, help="truncate episodes after this many steps")
    parser.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                        help="Gymnasium worlds: sample through gymnasium.vector.SyncVectorEnv, with a plain loop "
                             "over env.step, or from the table read from env.unwrapped.P (fast); "
                             f"default {DEFAULT_BACKEND}")
    parser.add_argument("--plot", metavar="PNG", help="save the learning curve to this file")
    parser.add_argument("--plot-actions", metavar="PNG",
                        help="save the start state's action probabilities over training")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_train)
    return parser


def _overrides(args: argparse.Namespace) -> dict:
    """Trainer options given on the command line (the others keep the recommended values)."""
    mapping = {
        "updates": "num_updates", "episodes_per_update": "episodes_per_update", "lr": "learning_rate",
        "gamma": "gamma", "baseline": "baseline", "group_size": "group_size", "entropy": "entropy_coef",
        "max_grad_norm": "max_grad_norm", "model": "model", "hidden": "hidden_sizes", "max_steps": "max_steps",
    }
    options = {field: getattr(args, name) for name, field in mapping.items() if getattr(args, name) is not None}
    if args.full_return:
        options["reward_to_go"] = False
    if args.gamma_t:
        options["gamma_t"] = True
    if args.normalize:
        options["normalize"] = True
    options["seed"] = args.seed
    options["progress"] = False if args.no_progress else None
    return options


def _describe(config, trainer: str) -> str:
    if trainer == "notes":
        return (f"notes' loop: {config.num_updates} episodes, one per update, Adam lr {config.learning_rate:g}, "
                f"gamma {config.gamma:g}, max_steps {config.max_steps}, seed {config.seed}")
    parts = [
        f"{config.num_updates} updates x {config.episodes_per_update} episodes", f"Adam lr {config.learning_rate:g}",
        f"gamma {config.gamma:g}",
        f"model {config.model}" + (f" {list(config.hidden_sizes)}" if config.model == "network" else ""),
        "reward-to-go" if config.reward_to_go else "full return", f"baseline {config.baseline}",
    ]
    if config.gamma_t:
        parts.append("gamma^t")
    if config.normalize:
        parts.append("normalized")
    if config.entropy_coef:
        parts.append(f"entropy {config.entropy_coef:g}")
    if config.max_grad_norm is not None:
        parts.append(f"clip {config.max_grad_norm:g}")
    parts += [f"max_steps {config.max_steps}", f"seed {config.seed}"]
    return "batched REINFORCE: " + ", ".join(parts)


def run_train(args: argparse.Namespace) -> int:
    """Train, print the policy and its exact score, save the plots asked for."""
    from .gym_training import train_gymnasium  # torch: only `train` imports the trainers
    from .gymnasium_grid import GYMNASIUM_WORLDS  # `train`'s only: `reinforce-edu grade` loads no world
    from .reinforce import train_notes_loop  # torch, as above
    from .trainer import make_config, recommended_config, train  # torch, as above

    options = _overrides(args)
    if args.trainer == "notes":
        episodes = args.episodes or 10_000
        kwargs = dict(num_episodes=episodes, seed=args.seed, progress=options["progress"])
        if args.lr is not None:
            kwargs["learning_rate"] = args.lr
        if args.gamma is not None:
            kwargs["gamma"] = args.gamma
        if args.max_steps is not None:
            kwargs["max_steps"] = args.max_steps
        result = train_notes_loop(args.world, **kwargs)  # a name: resolved by worlds.resolve_world
    else:
        config = make_config(recommended_config(args.world), **options)
        print(_describe(config, "batched"))
        if args.world in GYMNASIUM_WORLDS and args.backend != "table":
            result = train_gymnasium(args.world, config, backend=args.backend)
        else:
            result = train(args.world, config)
    if args.trainer == "notes":
        print(_describe(result.config, "notes"))
    print(f"trained on {getattr(result.world, 'name', args.world)} in {result.seconds:.2f} s "
          f"({result.history.steps[-1] if len(result.history) else 0} environment steps sampled)")
    print()
    print(result.world.render(policy=result.policy))
    print()
    print(result.summary())
    path = result.greedy_path()
    cells = getattr(result.world, "cells", None)
    if cells is not None and not hasattr(result.world, "env_id"):
        print("greedy path: " + " → ".join(f"({cells[s][0]},{cells[s][1]})" for s in path))
    for tolerance in (0.01, 0.02):
        episodes = result.episodes_to_within(tolerance)
        if episodes is not None:
            print(f"within {100 * tolerance:g}% of the optimum after {episodes} episodes")
    if args.plot or args.plot_actions:
        import matplotlib  # optional for training: only --plot needs it (and it must not load before use("Agg"))

        matplotlib.use("Agg")
        from .plotting.training import plot_action_probabilities, save_learning_curve  # needs matplotlib

        if args.plot:
            print(f"saved the learning curve to {save_learning_curve(result, args.plot)}")
        if args.plot_actions:
            import matplotlib.pyplot as plt  # after use("Agg")

            start = int(np.argmax(result.world.to_mdp().initial))
            ax = plot_action_probabilities(result, start)
            ax.figure.savefig(args.plot_actions, dpi=120)
            plt.close(ax.figure)
            print(f"saved the start state's action probabilities to {args.plot_actions}")
    return 0


def configure_grade(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``grade``: the grader's own (:func:`reinforce_edu.grading.cli.configure`)."""
    from .grading.cli import DESCRIPTION, configure  # a subcommand's package, loaded when it runs (no torch)

    parser.description = DESCRIPTION
    return configure(parser)


def configure_gradescope(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``gradescope``: :func:`reinforce_edu.grading.gradescope.add_parser` fills this parser."""
    from .grading.gradescope import add_parser  # a subcommand's package, as for `grade`

    class _This:  # the subparsers object add_parser expects, handing it the parser that already exists
        @staticmethod
        def add_parser(name: str, **kwargs) -> argparse.ArgumentParser:
            parser.description = kwargs.get("description", parser.description)
            return parser

    return add_parser(_This)


class LazyParser(argparse.ArgumentParser):
    """A subcommand's parser whose options (and the imports they need) are added when it is parsed.

    ``reinforce-edu --help`` lists the subcommands from their one-line help alone, and ``reinforce-edu grade``
    never runs ``train``'s imports: ``configure(parser)`` runs once, on the first parse.
    """

    def __init__(self, *args, configure: Callable[[argparse.ArgumentParser], Any] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._configure = configure

    def parse_known_args(self, args=None, namespace=None):
        if self._configure is not None:
            configure, self._configure = self._configure, None
            configure(self)
        return super().parse_known_args(args, namespace)


#: The subcommands: name, one-line help, the function that adds its options.
SUBCOMMANDS = (
    ("train", "train a policy with REINFORCE and score it exactly", configure_train),
    ("grade", "grade exercise files (see exercises/README.md)", configure_grade),
    ("gradescope", "write a Gradescope autograder zip (see exercises/README.md)", configure_gradescope),
)


def build_parser() -> argparse.ArgumentParser:
    """The ``reinforce-edu`` argument parser with its subcommands (each configured when it is parsed)."""
    parser = argparse.ArgumentParser(
        prog="reinforce-edu", description="REINFORCE from the ground up: train policies, grade exercises.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="command", parser_class=LazyParser)
    subparsers.required = True
    for name, summary, configure in SUBCOMMANDS:
        subparsers.add_parser(name, help=summary, configure=configure)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``reinforce-edu`` and ``python -m reinforce_edu``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)  # a subcommand imports its modules here
    except ImportError as error:  # an extra it needs is not installed: the message has the pip command
        print(f"reinforce-edu: error: {error}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError, ImportError) as error:
        print(f"reinforce-edu {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
