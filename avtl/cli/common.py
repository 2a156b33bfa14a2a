"""Small helpers shared by the CLI modules."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def add_seed(p: argparse.ArgumentParser, default: int = 0) -> None:
    # No default in the text: several commands use ArgumentDefaultsHelpFormatter, which appends it.
    p.add_argument("--seed", type=int, default=default, help="random seed (same seed, same output)")


def add_out(p: argparse.ArgumentParser, required: bool = True, help: str = "output folder") -> None:
    p.add_argument("--out", type=Path, required=required, help=help)


def progress(iterable=None, **kwargs):
    """tqdm progress bar on stderr, silenced when AVTL_NO_PROGRESS=1 (tests)."""
    from tqdm.auto import tqdm

    disable = os.environ.get("AVTL_NO_PROGRESS") == "1"
    return tqdm(iterable, disable=disable, dynamic_ncols=True, **kwargs)
