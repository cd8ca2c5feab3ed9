"""The ``fjoin`` command: one subcommand per job, each in its own module.

Every module behind a subcommand offers ``add_arguments(parser)`` and ``run(args) -> int`` and
keeps its heavy imports (torch, the renderer) inside ``run``, so building the parser stays
cheap and ``fjoin demo`` never imports torch. Where a subcommand reports results it takes
``--json`` and then prints exactly one JSON object on stdout; progress and logs go to stderr.

A bad input the code names (a ``ValueError``, ``KeyError`` or ``OSError``: an unknown
formation, a file that is not a policy or a recording, a config key that does not exist) ends
the command with ``fjoin COMMAND: the message`` on stderr and exit status 2, not a traceback;
``FJOIN_TRACEBACK=1`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# name -> (module, help). "train" has its own second level.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("train.demo", "run one seeded joining episode and write a GIF"),
    "bench": ("train.bench", "measure simulation, rendering and perception speed"),
    "groups-eval": ("train.groups_eval", "evaluate group detection on recorded groups"),
    "evaluate": ("train.evaluate", "run seeded joining episodes and report metrics"),
    "perceive": ("train.perceive", "perceive the scene in a real pose estimator's keypoints"),
}
TRAIN_COMMANDS: dict[str, tuple[str, str]] = {
    "perception": ("train.perception_train", "generate data, train and evaluate perception"),
    "ppo": ("train.ppo_train", "train a PPO joining policy"),
}


def positive_int(text: str) -> int:
    """An argparse ``type``: a whole number of at least 1 (steps, frames, episodes)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fjoin", description="fjoin: a robot that joins a conversation the way a person would"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        _add(sub, name, module, help_text)
    train = sub.add_parser("train", help="train perception models or a PPO policy")
    train_sub = train.add_subparsers(dest="what", required=True, metavar="WHAT")
    for name, (module, help_text) in TRAIN_COMMANDS.items():
        _add(train_sub, name, module, help_text)
    return parser


def _add(sub: argparse._SubParsersAction, name: str, module: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text, description=help_text)
    p.set_defaults(_module=module, _parser=p)
    importlib.import_module(module).add_arguments(p)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        # Reported by the subcommand's own parser, so that its usage is the one printed.
        getattr(args, "_parser", parser).error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except (ValueError, KeyError, OSError) as err:
        if os.environ.get("FJOIN_TRACEBACK") == "1":
            raise
        command = " ".join(filter(None, [args.command, getattr(args, "what", None)]))
        # A KeyError's str() is the repr of its key; its message is its first argument.
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"fjoin {command}: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
