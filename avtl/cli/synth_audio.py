"""``avtl synth audio``: the handheld crossing-audio training set (the paper's red.wav / green.wav layout)."""

from __future__ import annotations

import time
from argparse import SUPPRESS

from avtl.cli.options import add_interval, add_out, add_overwrite, add_seed, progress, ranged


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "audio",
        help="generate handheld crossing audio: red.wav + green.wav or red/ + green/ clips",
        description=(
            "Generate synthetic handheld recordings of accessible pedestrian signals at several "
            "crossings and street scenes: DON'T WALK locator pips, the WALK alert and ticks (300-600 ms "
            "after the light turns green), clearance; in traffic, voices, horns and wind. Writes red.wav "
            "and green.wav of --seconds each (or class folders of clips), segments.csv (where each "
            "stretch came from) and handheld.json."
        ),
    )
    add_out(p, contents="red.wav + green.wav (or red/, green/), segments.csv, handheld.json")
    add_overwrite(p)
    p.add_argument(
        "--seconds",
        type=ranged(float, 1.0, 86400.0),
        default=600.0,
        metavar="S",
        help="seconds of audio per class, 1..86400 (default 600)",
    )
    add_seed(p)
    p.add_argument(
        "--region",
        choices=("au", "us"),
        default="au",
        help="signal sounds: Australian or US (MUTCD) (default au)",
    )
    # --profile names colour profiles everywhere else; the old spelling stays hidden for one release
    p.add_argument("--profile", dest="region", choices=("au", "us"), default=SUPPRESS, help=SUPPRESS)
    p.add_argument(
        "--layout",
        choices=("two-file", "folders"),
        default="two-file",
        help="two-file: red.wav + green.wav (the paper's); folders: red/*.wav + green/*.wav "
        "(default two-file)",
    )
    p.add_argument(
        "--sample-rate",
        type=ranged(int, 8000, 192000),
        default=16000,
        metavar="HZ",
        help="sample rate in Hz, 8000..192000 (default 16000)",
    )
    p.add_argument(
        "--clip-seconds",
        type=ranged(float, 0.5, 3600.0),
        metavar="S",
        default=10.0,
        help="longest clip in the folders layout, seconds (default 10)",
    )
    p.add_argument(
        "--crossings",
        type=ranged(int, 1, 1000),
        default=5,
        metavar="N",
        help="number of crossings (APS devices) recorded, >= 1 (default 5)",
    )
    add_interval(
        p,
        "--snr",
        ranged(float, -60.0, 80.0),
        None,
        help="draw each session's WALK-tick SNR (dB, -60..80, LO <= HI) uniformly from LO..HI instead of "
        "the level model",
    )
    p.add_argument(
        "--robot-share",
        type=ranged(float, 0.0, 1.0),
        default=0.0,
        metavar="F",
        help="share of sessions recorded from the robot instead of by hand, in a robot condition drawn "
        "evenly (stationary, occluded, moving: the robot's own footsteps and motors); segments.csv's "
        "condition column says which (default 0: handheld only)",
    )
    p.add_argument("--preview", action="store_true", help="also write OUT/preview.png (spectrograms)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from avtl.app.outputs import OutputFolder
    from avtl.media import read_audio
    from avtl.synth.audio import generate_handheld, make_preview

    folder = OutputFolder(args.out, overwrite=args.overwrite)
    started = time.perf_counter()
    with folder, progress(total=round(2 * args.seconds), unit="s", desc="synth audio") as bar:
        result = generate_handheld(
            folder.path,
            args.seconds,
            args.seed,
            profile=args.region,
            sample_rate=args.sample_rate,
            layout=args.layout,
            clip_s=args.clip_seconds,
            n_crossings=args.crossings,
            snr_db_range=tuple(args.snr) if args.snr else None,
            robot_share=args.robot_share,
            on_progress=lambda s: bar.update(min(bar.total - bar.n, round(s))),
        )
    elapsed = time.perf_counter() - started
    out_dir = folder.final
    n_red = sum(1 for s in result.segments if s.label == "red")
    n_green = len(result.segments) - n_red
    snrs = np.array([s.snr_db for s in result.segments])
    print(
        f"wrote {len(result.files)} file(s) to {out_dir}: {args.seconds:g} s red ({n_red} pieces) + "
        f"{args.seconds:g} s green ({n_green} pieces), {args.crossings} crossings, profile {args.region}, "
        f"WALK-tick SNR {snrs.min():.1f}..{snrs.max():.1f} dB (median {np.median(snrs):.1f}), "
        f"{elapsed:.1f} s ({2 * args.seconds / max(elapsed, 1e-9):.0f}x real time)"
    )
    if args.preview:
        sr = args.sample_rate
        if args.layout == "two-file":
            red, green = (read_audio(out_dir / f"{c}.wav", sr) for c in ("red", "green"))
        else:
            red, green = (
                np.concatenate(
                    [read_audio(out_dir / s.file, sr) for s in result.segments if s.label == c][:2]
                )
                for c in ("red", "green")
            )
        path = make_preview(out_dir / "preview.png", args.region, args.seed, sr, red, green)
        print(f"preview: {path}")
    return 0
