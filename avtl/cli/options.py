"""The one CLI vocabulary: shared option helpers, validated numeric types and the progress helper.

Every ``avtl`` command builds its options from here so that one concept has one name, one range and one
help text across commands:

==================  =====================================================================================
``add_seed``        ``--seed N`` (0 <= N < 2**32); same seed, same output
``add_out``         ``--out DIR``: always a folder; files inside it have fixed names the command documents
``add_out_model``   ``--out MODEL.onnx``: for the commands that write exactly one model (+ its manifest)
``add_json``        ``--json``: print the result as JSON on stdout (messages and progress go to stderr)
``add_overwrite``   ``--overwrite``: allow replacing a non-empty ``--out`` folder
``add_conf``        ``--conf P`` (0 <= P <= 1): detector confidence threshold
``add_profile``     ``--profile FILE|NAME``: colour profile for the HSV step (old ``--hsv-profile``,
                    ``--ranges`` are hidden aliases)
``add_frame_ms``    ``--frame-ms MS`` (> 0): data point / audio frame length (old ``--point-ms`` hidden)
``add_trees``       ``--trees N`` (>= 1): random-forest trees (old ``--n-estimators`` hidden)
``add_jobs``        ``--jobs N`` (>= 1): worker *processes*
``add_threads``     ``--threads N`` (>= 1): intra-op *threads* of one process (ONNX Runtime, torch)
``add_config``      ``--config pipeline.yaml``: a pipeline configuration (``avtl config show``)
==================  =====================================================================================

Numeric options take their ``type=`` from :func:`ranged` (``ranged(int, lo=1)``, ``ranged(float, 0, 1)``),
which refuses NaN and infinities and words its errors ``must be ...`` so argparse prints e.g.
``avtl run: error: argument --conf: must be a number in [0, 1], got 2``. Comma-separated lists use
:func:`listed` and ``LO HI`` pairs :func:`add_interval` (refuses LO > HI).

``progress(...)`` draws a tqdm bar when stderr is a terminal; in a log (stderr not a TTY) it prints at most
one plain line every :data:`LOG_INTERVAL_S` seconds. ``AVTL_NO_PROGRESS=1`` silences it (tests).

Every ``add_*`` helper accepts ``aliases=`` (extra, hidden old spellings) and returns nothing. These names
and signatures are stable API for the command modules; add parameters only as keyword arguments.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from avtl.core.constants import DEFAULT_DETECTOR_CONF, DEFAULT_POINT_S, DETECTOR_BACKENDS

SEED_MAX = 2**32 - 1
LOG_INTERVAL_S = 5.0

# --------------------------------------------------------------------------- validated numeric types


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _range_text(kind: type, lo, hi, lo_open: bool, hi_open: bool) -> str:
    noun = "an integer" if kind is int else "a number"
    if lo is not None and hi is not None:
        return f"{noun} in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{noun} {'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{noun} {'<' if hi_open else '<='} {_fmt(hi)}"
    return f"a finite {'integer' if kind is int else 'number'}"


def ranged(
    kind: type = float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Callable[[str], Any]:
    """An argparse ``type=`` that parses ``kind`` (int or float) and checks ``lo <= x <= hi``.

    ``lo_open``/``hi_open`` make a bound strict (``ranged(float, 0, lo_open=True)``: x > 0). NaN and
    infinities are always refused. The error reads ``must be <range>, got <text>``. The returned callable
    has a readable ``__name__`` and a ``range_text`` attribute for help texts.
    """
    if kind not in (int, float):
        raise TypeError("ranged() takes int or float")
    text = _range_text(kind, lo, hi, lo_open, hi_open)

    def parse(s: str):
        raw = str(s).strip()
        try:
            if kind is int:
                value = int(raw)
            else:
                value = float(raw)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {text}, got {s!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be {text}, got {s!r}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise argparse.ArgumentTypeError(f"must be {text}, got {raw}")
        if hi is not None and (value > hi or (hi_open and value == hi)):
            raise argparse.ArgumentTypeError(f"must be {text}, got {raw}")
        return value

    parse.__name__ = "integer" if kind is int else "number"
    parse.range_text = text  # type: ignore[attr-defined]
    return parse


def listed(item: Callable[[str], Any], *, min_items: int = 1) -> Callable[[str], list]:
    """An argparse ``type=`` for a comma-separated list of ``item`` (e.g. ``listed(ranged(int, lo=1))``).

    Empty items (``"13,,20"``, ``","``) and fewer than ``min_items`` values are refused.
    """

    def parse(s: str) -> list:
        parts = [p.strip() for p in str(s).split(",")]
        if any(p == "" for p in parts):
            raise argparse.ArgumentTypeError(f"must be a comma-separated list with no empty items, got {s!r}")
        values = []
        for p in parts:
            try:
                values.append(item(p))
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f"{exc} (in {s!r})") from None
        if len(values) < min_items:
            raise argparse.ArgumentTypeError(f"must list at least {min_items} value(s), got {s!r}")
        return values

    parse.__name__ = "list"
    return parse


class _OrderedPair(argparse.Action):
    """``nargs=2`` action that refuses LO > HI."""

    def __call__(self, parser, namespace, values, option_string=None):
        lo, hi = values
        if lo > hi:
            parser.error(f"argument {option_string}: must be LO HI with LO <= HI, got {_fmt(lo)} {_fmt(hi)}")
        setattr(namespace, self.dest, tuple(values))


def add_interval(
    p: argparse.ArgumentParser,
    flag: str,
    item: Callable[[str], Any],
    default: Sequence | None,
    help: str,
    **kwargs,
) -> None:
    """``FLAG LO HI`` with each value parsed by ``item`` (a :func:`ranged` type) and LO <= HI checked."""
    p.add_argument(
        flag,
        nargs=2,
        type=item,
        default=tuple(default) if default is not None else None,
        metavar=("LO", "HI"),
        action=_OrderedPair,
        help=help,
        **kwargs,
    )


def _hidden_aliases(p: argparse.ArgumentParser, aliases: Iterable[str], dest: str, **kwargs) -> None:
    # default=SUPPRESS: the visible option's default wins; the alias only sets dest when given.
    for alias in aliases:
        p.add_argument(alias, dest=dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)


# --------------------------------------------------------------------------- shared options


def add_seed(p: argparse.ArgumentParser, default: int = 0, *, help: str | None = None) -> None:
    # No default in the text: several commands use ArgumentDefaultsHelpFormatter, which appends it.
    p.add_argument(
        "--seed",
        type=ranged(int, 0, SEED_MAX),
        default=default,
        help=help or "random seed (same seed, same output)",
    )


def add_out(
    p: argparse.ArgumentParser,
    *,
    required: bool = True,
    default: Path | None = None,
    contents: str | None = None,
    aliases: Sequence[str] = (),
    help: str | None = None,
) -> None:
    """``--out DIR``: always a folder. ``contents`` names the files written inside it (for the help);
    ``help`` replaces the whole text.

    With :mod:`avtl.app.outputs` the folder is written complete or not at all, and a non-empty one is
    refused unless ``--overwrite`` (add it with :func:`add_overwrite`).
    """
    text = "output FOLDER (created; a non-empty one needs --overwrite)"
    if contents:
        text += f"; writes {contents}"
    if help:
        text = help
    p.add_argument(
        "--out",
        type=Path,
        required=required and default is None,
        default=default,
        metavar="DIR",
        help=text,
    )
    _hidden_aliases(p, aliases, "out", type=Path)


def add_out_model(p: argparse.ArgumentParser, *, required: bool = True, what: str = "model") -> None:
    """``--out MODEL.onnx``: for a command that writes exactly one model file (and its manifest beside it)."""
    p.add_argument(
        "--out",
        type=Path,
        required=required,
        default=None,
        metavar="MODEL.onnx",
        help=f"the one {what} file this command writes (MODEL.json, its manifest, is written beside it)",
    )


def add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json",
        action="store_true",
        help="print the result as one JSON object on stdout (messages and progress go to stderr)",
    )


def add_overwrite(p: argparse.ArgumentParser, *, help: str | None = None) -> None:
    p.add_argument(
        "--overwrite",
        action="store_true",
        help=help
        or "replace the contents of a non-empty --out folder (never '.', $HOME or the input's folder)",
    )


def add_conf(
    p: argparse.ArgumentParser, default: float = DEFAULT_DETECTOR_CONF, *, aliases: Sequence[str] = ()
) -> None:
    shown = DEFAULT_DETECTOR_CONF if default is None else default
    p.add_argument(
        "--conf",
        type=ranged(float, 0.0, 1.0),
        default=default,
        metavar="P",
        help=f"detector confidence threshold, 0..1 (default {shown:g})",
    )
    _hidden_aliases(p, aliases, "conf", type=ranged(float, 0.0, 1.0))


def add_profile(
    p: argparse.ArgumentParser,
    default: str | None = None,
    *,
    aliases: Sequence[str] = ("--hsv-profile", "--ranges"),
    help: str | None = None,
) -> None:
    """``--profile FILE|NAME``: a colour profile for the HSV step, read by
    :func:`avtl.models.colour_profile.load_profile` (a shipped name such as ``north-america`` or a
    JSON/YAML file). ``--hsv-profile`` and ``--ranges`` stay as hidden aliases for one release."""
    p.add_argument(
        "--profile",
        default=default,
        metavar="FILE|NAME",
        help=help
        or "colour profile for the HSV step: a shipped name (default, north-america...) or JSON/YAML",
    )
    _hidden_aliases(p, aliases, "profile")


def add_frame_ms(
    p: argparse.ArgumentParser,
    default: float = DEFAULT_POINT_S * 1000.0,
    *,
    aliases: Sequence[str] = ("--point-ms",),
    help: str | None = None,
) -> None:
    t = ranged(float, 0.0, 60_000.0, lo_open=True)
    p.add_argument(
        "--frame-ms",
        type=t,
        default=default,
        metavar="MS",
        help=help or "data point (audio frame) length in milliseconds, > 0",
    )
    _hidden_aliases(p, aliases, "frame_ms", type=t)


def add_trees(
    p: argparse.ArgumentParser, default: int = 100, *, aliases: Sequence[str] = ("--n-estimators",)
) -> None:
    t = ranged(int, 1, 100_000)
    p.add_argument("--trees", type=t, default=default, metavar="N", help="random-forest trees, >= 1")
    _hidden_aliases(p, aliases, "trees", type=t)


def add_jobs(
    p: argparse.ArgumentParser, default: int = 1, *, aliases: Sequence[str] = (), help: str | None = None
) -> None:
    t = ranged(int, 1, 1024)
    p.add_argument("--jobs", type=t, default=default, metavar="N", help=help or "worker processes, >= 1")
    _hidden_aliases(p, aliases, "jobs", type=t)


def add_threads(
    p: argparse.ArgumentParser,
    default: int | None = None,
    *,
    aliases: Sequence[str] = (),
    help: str | None = None,
) -> None:
    t = ranged(int, 1, 1024)
    p.add_argument(
        "--threads",
        type=t,
        default=default,
        metavar="N",
        help=help or "intra-op threads of one process (ONNX Runtime / torch), >= 1 (default: AVTL_THREADS)",
    )
    _hidden_aliases(p, aliases, "threads", type=t)


def add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="pipeline.yaml",
        help="pipeline configuration YAML (keys in docs/config.md; 'avtl config show' prints the defaults); "
        "command-line options given explicitly override it",
    )


# --------------------------------------------------------------------------- pipeline options

#: (argparse dest, dotted pipeline.yaml key) of the options that override a ``--config`` file.
PIPELINE_OVERRIDES = (
    ("detector", "models.detector"),
    ("audio_model", "models.audio"),
    ("fusion_model", "models.fusion"),
    ("backend", "models.backend"),
    ("conf", "detector.conf"),
    ("nms_iou", "detector.nms_iou"),
    ("profile", "hsv.profile"),
    ("min_pixels", "hsv.min_pixels"),
    ("frames", "frames.policy"),
    ("stride", "frames.stride"),
    ("primary", "primary"),
)


def add_pipeline_options(p: argparse.ArgumentParser) -> None:
    """The pipeline's options (run, evaluate, demo): each overrides the same key of ``--config``.

    Their argparse defaults are ``None`` (so an option the user gave can be told from one left out); the
    effective values come from :func:`pipeline_config_from_args`. Defaults shown in the help are
    :class:`avtl.pipeline.stream.PipelineConfig`'s.
    """
    from avtl.core.constants import (
        DEFAULT_AUDIO_MODEL,
        DEFAULT_COLOUR_PROFILE,
        DEFAULT_DETECTOR,
        DEFAULT_FUSION_MODEL,
        DEFAULT_MIN_PIXELS,
        DEFAULT_NMS_IOU,
    )

    primary_choices = (
        "feature",
        "decision",
        "vision",
        "audio",
        "feature+temporal",
        "decision+temporal",
        "feature+abstain",
        "decision+abstain",
    )
    add_config(p)
    g = p.add_argument_group("models")
    g.add_argument(
        "--detector",
        default=None,
        help=f"PTL detector: shipped name or .onnx; 'gt': the video's ground-truth boxes; 'none': audio only "
        f"(default {DEFAULT_DETECTOR})",
    )
    g.add_argument(
        "--audio-model",
        default=None,
        help=f"audio classifier: name or .onnx, or 'none' (default {DEFAULT_AUDIO_MODEL})",
    )
    g.add_argument(
        "--fusion-model",
        default=None,
        help=f"feature-level fusion model: name or .onnx, or 'none' (default {DEFAULT_FUSION_MODEL})",
    )
    add_conf(g, default=None)
    g.add_argument(
        "--nms-iou",
        type=ranged(float, 0.0, 1.0),
        default=None,
        metavar="IOU",
        help=f"detector NMS IoU threshold, 0..1 (default {DEFAULT_NMS_IOU})",
    )
    g.add_argument(
        "--backend",
        choices=DETECTOR_BACKENDS,
        default=None,
        help="detector backend (default auto: openvino-bf16 where OpenVINO is installed and the CPU has "
        "AMX, else onnxruntime; onnxruntime gives the same boxes on every machine)",
    )
    add_profile(
        g,
        default=None,
        help=f"HSV colour profile: shipped name or JSON/YAML file (default {DEFAULT_COLOUR_PROFILE})",
    )
    g.add_argument(
        "--min-pixels",
        type=ranged(int, 1),
        default=None,
        metavar="N",
        help=f"fewest coloured pixels in a box for HSV to decide, >= 1 (default {DEFAULT_MIN_PIXELS})",
    )
    add_threads(g, help="detector intra-op threads, >= 1 (default: AVTL_THREADS or up to 4)")
    s = p.add_argument_group("data points and stages")
    add_frame_ms(s, default=None, help="data point (audio frame) length in ms, > 0 (default 250)")
    s.add_argument(
        "--frames",
        choices=("paper", "all"),
        default=None,
        help="frame selection: 'paper' (default): every other of the first floor(point*fps) frames; 'all'",
    )
    s.add_argument(
        "--stride", type=ranged(int, 1), default=None, metavar="N", help="analyse every N-th eligible frame"
    )
    s.add_argument(
        "--primary",
        choices=primary_choices,
        default=None,
        help="method whose answer is 'state' (default decision+temporal, the best on the benchmark; "
        "with --no-temporal: decision)",
    )
    s.add_argument("--no-temporal", action="store_true", help="switch off the light-cycle temporal filter")
    s.add_argument("--no-abstain", action="store_true", help="switch off the abstain-on-conflict rule")
    s.add_argument("--no-onset", action="store_true", help="switch off the walk-onset alert detector")
    s.add_argument("--sequential", action="store_true", help="decode and analyse in one thread (no overlap)")


def pipeline_config_from_args(args: argparse.Namespace, keep_frames: bool = False):
    """``--config`` (or the defaults) with every pipeline option the user gave applied on top."""
    from avtl.pipeline.stream import PipelineConfig

    config_path = getattr(args, "config", None)
    config = PipelineConfig.from_yaml(config_path) if config_path else PipelineConfig()
    changes = {}
    for dest, key in PIPELINE_OVERRIDES:
        value = getattr(args, dest, None)
        if value is not None:
            changes[key] = value
    if getattr(args, "frame_ms", None) is not None:
        changes["point_s"] = args.frame_ms / 1000.0
    for flag, key in (
        ("no_temporal", "temporal.enabled"),
        ("no_abstain", "abstain.enabled"),
        ("no_onset", "onset.enabled"),
    ):
        if getattr(args, flag, False):
            changes[key] = False
    config = config.updated(changes, "command line")
    config.keep_frames = keep_frames
    return config


# --------------------------------------------------------------------------- progress


def _progress_disabled() -> bool:
    return os.environ.get("AVTL_NO_PROGRESS") == "1"


class LogProgress:
    """tqdm's small surface (update, reset, close, n, total, set_description, set_postfix_str, iteration,
    context manager) printing a plain line at most every ``interval_s`` seconds, for logs and CI."""

    def __init__(
        self,
        iterable=None,
        total: float | None = None,
        desc: str = "",
        unit: str = "it",
        interval_s: float = LOG_INTERVAL_S,
        file=None,
        disable: bool = False,
        **_ignored,
    ):
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.total = total
        self.desc = desc
        self.unit = unit
        self.n = 0
        self.interval_s = interval_s
        self.file = file
        self.disable = disable
        self.postfix = ""
        self._t0 = time.monotonic()
        self._last = self._t0
        self._printed = False
        self._closed = False

    def _line(self, final: bool = False) -> str:
        elapsed = time.monotonic() - self._t0
        head = f"{self.desc}: " if self.desc else ""
        if self.total:
            body = f"{self.n:g}/{self.total:g} {self.unit} ({100.0 * self.n / self.total:.0f}%)"
        else:
            body = f"{self.n:g} {self.unit}"
        tail = f" {self.postfix}" if self.postfix else ""
        return f"{head}{body}{' done' if final else ''} in {elapsed:.0f} s{tail}"

    def _emit(self, final: bool = False) -> None:
        print(self._line(final), file=self.file or sys.stderr, flush=True)
        self._printed = True
        self._last = time.monotonic()

    def update(self, n: float = 1) -> None:
        self.n += n
        if not self.disable and time.monotonic() - self._last >= self.interval_s:
            self._emit()

    def reset(self, total: float | None = None) -> None:
        self.n = 0
        self.total = total
        self._t0 = self._last = time.monotonic()

    def set_description(self, desc: str = "", refresh: bool = True) -> None:
        self.desc = desc

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = s

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        # A closing line only for a bar that lived long enough to have reported: short bars stay silent.
        if not self._closed and not self.disable and self._printed:
            self._emit(final=True)
        self._closed = True

    def __iter__(self):
        for x in self.iterable:
            yield x
            self.update(1)
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def progress(iterable=None, **kwargs):
    """A progress bar on stderr: tqdm on a terminal, :class:`LogProgress` lines otherwise.

    Takes tqdm's keywords (``total``, ``desc``, ``unit``...). Silenced when ``AVTL_NO_PROGRESS=1``.
    """
    disable = _progress_disabled()
    if not disable and not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()):
        return LogProgress(iterable, **kwargs)
    from tqdm.auto import tqdm

    return tqdm(iterable, disable=disable, dynamic_ncols=True, **kwargs)
