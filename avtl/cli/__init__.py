"""The ``avtl`` command line.

Each command lives in its own module exposing ``register(subparsers)``; a module adds its parser with
``set_defaults(func=handler)``. Handlers import heavy libraries inside themselves so that ``avtl --help``
stays fast and the runtime commands never import torch.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from avtl import __version__

# (group, help, modules registering into that group); group None = top-level commands.
_COMMANDS: list[tuple[str | None, str, list[str]]] = [
    ("synth", "generate the synthetic crossing world", ["synth_images", "synth_audio", "synth_video"]),
    (
        "train",
        "train detectors and classifiers, export ONNX + manifest",
        ["train_detector", "train_audio", "train_fusion"],
    ),
    ("vision", "vision tools: evaluation, hue analysis, crop classification", ["vision"]),
    ("audio", "audio tools: evaluation and the MFCC sweep", ["audio"]),
    (None, "", ["run", "evaluate", "demo", "benchmark"]),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="avtl",
        description="Audio-visual pedestrian traffic light state detection for urban robots.",
    )
    parser.add_argument("--version", action="version", version=f"avtl {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    for group, help_text, modules in _COMMANDS:
        if group is None:
            target = top
        else:
            group_parser = top.add_parser(group, help=help_text, description=help_text)
            target = group_parser.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND")
            group_parser.set_defaults(func=_print_help(group_parser))
        for name in modules:
            importlib.import_module(f"avtl.cli.{name}").register(target)
    return parser


def _print_help(p: argparse.ArgumentParser):
    def show(_args) -> int:
        p.print_help()
        return 2

    return show


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        # Expected user-facing failures (bad paths, bad media, bad options) get one line, not a traceback.
        if args.verbose:
            raise
        print(f"avtl: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
