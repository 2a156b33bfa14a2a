"""The paper's cross-comparison: classifier x number of MFCC x deltas x audio frame length.

For each frame length the recordings are split once (leakage-free, :func:`avtl.train.audio.split_windows`)
and MFCC features are extracted once with the largest N and deltas in the grid; every smaller configuration
is a column slice of those (:func:`avtl.train.audio.slice_features`), so the grid costs four feature
extractions, not 192. The fits run in parallel with joblib (``jobs`` processes).

Outputs (:func:`write_sweep_outputs`): ``sweep.csv``, ``sweep.json``, ``mfcc_cross.png`` (accuracy against N,
one line per classifier x frame length, one panel per delta setting, like the paper's figure mfcc_cross)
and ``frame_length_table.md`` / ``.tex`` (accuracy per classifier and frame length at N=24 without deltas,
like the paper's table audioframelength).
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from avtl.core.mfcc import MfccConfig
from avtl.train.audio import (
    classification_metrics,
    make_classifier,
    slice_features,
    split_windows,
    window_features,
)

PAPER_N_MFCC = (10, 12, 14, 16, 18, 20, 24, 28)
PAPER_DELTAS = (0, 1, 2)
PAPER_FRAMES_MS = (250, 500, 750, 1000)
CLASSIFIER_LABELS = {"rf": "Random Forest", "knn": "k-NN"}


@dataclass
class SweepGrid:
    classifiers: tuple[str, ...] = ("rf", "knn")
    n_mfcc: tuple[int, ...] = PAPER_N_MFCC
    deltas: tuple[int, ...] = PAPER_DELTAS
    frames_ms: tuple[float, ...] = PAPER_FRAMES_MS

    @property
    def size(self) -> int:
        return len(self.classifiers) * len(self.n_mfcc) * len(self.deltas) * len(self.frames_ms)


@dataclass
class SweepResult:
    rows: list[dict]
    grid: SweepGrid
    settings: dict = field(default_factory=dict)

    def best(self) -> dict:
        return max(self.rows, key=lambda r: (r["accuracy"], -r["n_features"]))


def _fit_and_score(X_train, y_train, X_test, y_test, classifier, seed, params) -> dict:
    model = make_classifier(classifier, seed=seed, **params)
    t0 = time.perf_counter()
    model.fit(X_train, y_train)
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    pred = model.predict(X_test)
    predict_s = time.perf_counter() - t0
    m = classification_metrics(y_test, pred)
    return {
        "accuracy": m["accuracy"],
        "accuracy_red": m["per_class_accuracy"]["red"],
        "accuracy_green": m["per_class_accuracy"]["green"],
        "confusion_matrix": m["confusion_matrix"],
        "fit_s": fit_s,
        "predict_ms_per_frame": 1e3 * predict_s / max(1, len(y_test)),
    }


def run_sweep(
    recordings,
    grid: SweepGrid | None = None,
    seed: int = 0,
    jobs: int = 2,
    base_config: MfccConfig | None = None,
    split_params: dict | None = None,
    classifier_params: dict[str, dict] | None = None,
    progress=None,
    groups: dict | None = None,
) -> SweepResult:
    """Every grid cell's held-out accuracy. ``progress`` (a tqdm bar) advances once per fitted model;
    ``groups`` selects the split by crossing (:func:`avtl.train.audio.split_windows`)."""
    from joblib import Parallel, delayed

    grid = grid or SweepGrid()
    base_config = base_config or MfccConfig()
    split_params = {"test_fraction": 0.3, "n_blocks": 10, "guard_s": 1.0, **(split_params or {})}
    params = {"rf": {"n_estimators": 100, "max_depth": 16, "min_samples_leaf": 2}, "knn": {"n_neighbors": 5}}
    for k, v in (classifier_params or {}).items():
        params[k] = {**params.get(k, {}), **v}
    full_config = base_config.replace(n_mfcc=max(grid.n_mfcc), deltas=max(grid.deltas))
    if progress is not None:
        progress.reset(total=grid.size)
    rows: list[dict] = []
    feature_seconds = 0.0
    with Parallel(n_jobs=jobs, return_as="generator") as parallel:
        for frame_ms in grid.frames_ms:
            frame_s = frame_ms / 1000.0
            split = split_windows(recordings, frame_s, seed=seed, groups=groups, **split_params)
            t0 = time.perf_counter()
            X_full = window_features(recordings, split, full_config)
            feature_seconds += time.perf_counter() - t0
            y = split.label
            train, test = ~split.is_test, split.is_test
            cells = [(c, n, d) for d in grid.deltas for n in grid.n_mfcc for c in grid.classifiers]
            tasks = []
            for c, n, d in cells:
                X = slice_features(X_full, full_config, n, d)
                tasks.append(
                    delayed(_fit_and_score)(X[train], y[train], X[test], y[test], c, seed, params[c])
                )
            for (c, n, d), score in zip(cells, parallel(tasks), strict=True):
                rows.append(
                    {
                        "classifier": c,
                        "n_mfcc": n,
                        "deltas": d,
                        "frame_ms": frame_ms,
                        "n_features": n * (1 + d) * (2 if base_config.summary == "mean+std" else 1),
                        "n_train": int(train.sum()),
                        "n_test": int(test.sum()),
                        **score,
                    }
                )
                if progress is not None:
                    progress.update(1)
    settings = {
        "seed": seed,
        "jobs": jobs,
        "base_config": base_config.to_dict(),
        "split": {**split_params, "by": "groups" if groups is not None else "blocks/files"},
        "classifier_params": params,
        "feature_extraction_s": feature_seconds,
        "seconds_per_class": {
            c: round(sum(r.duration_s for r in recordings if r.label == c), 3) for c in ("red", "green")
        },
    }
    return SweepResult(rows, grid, settings)


# --- outputs -----------------------------------------------------------------------------------------------


def _table_rows(result: SweepResult, n_mfcc: int, deltas: int) -> list[dict]:
    return sorted(
        (r for r in result.rows if r["n_mfcc"] == n_mfcc and r["deltas"] == deltas),
        key=lambda r: (list(CLASSIFIER_LABELS).index(r["classifier"]), r["frame_ms"]),
    )


def table_n(result: SweepResult, preferred: int = 24) -> int:
    ns = sorted({r["n_mfcc"] for r in result.rows})
    return preferred if preferred in ns else min(ns, key=lambda n: abs(n - preferred))


def frame_length_table_markdown(result: SweepResult, n_mfcc: int = 24, deltas: int = 0) -> str:
    """Markdown table of accuracy per classifier and frame length (best cell in bold)."""
    rows = _table_rows(result, n_mfcc, deltas)
    if not rows:
        return ""
    best = max(r["accuracy"] for r in rows)
    lines = [
        f"Accuracy on the held-out 30 % with {n_mfcc} MFCC"
        + ("" if deltas == 0 else f" + {'delta' if deltas == 1 else 'delta and delta-delta'}")
        + " (red/green):",
        "",
        "| Classifier | Frame length | Accuracy | Red | Green |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        acc = f"{100 * r['accuracy']:.1f}%"
        frame = f"{r['frame_ms']:g} ms"
        if r["accuracy"] == best:
            acc, frame = f"**{acc}**", f"**{frame}**"
        lines.append(
            f"| {CLASSIFIER_LABELS.get(r['classifier'], r['classifier'])} | {frame} | {acc} | "
            f"{100 * r['accuracy_red']:.1f}% | {100 * r['accuracy_green']:.1f}% |"
        )
    return "\n".join(lines) + "\n"


def frame_length_table_latex(result: SweepResult, n_mfcc: int = 24, deltas: int = 0) -> str:
    rows = _table_rows(result, n_mfcc, deltas)
    if not rows:
        return ""
    best = max(r["accuracy"] for r in rows)
    out = [r"\begin{tabular}{|l|c|c|}", r"\hline", r"Classifier & Frame Length & Accuracy \\ \hline"]
    for clf in CLASSIFIER_LABELS:
        sub = [r for r in rows if r["classifier"] == clf]
        for i, r in enumerate(sub):
            cell = f"{100 * r['accuracy']:.1f}\\%"
            frame = f"{r['frame_ms']:g}ms"
            if r["accuracy"] == best:
                cell, frame = rf"\textbf{{{cell}}}", rf"\textbf{{{frame}}}"
            name = CLASSIFIER_LABELS[clf] if i == 0 else ""
            end = r"\\ \hline" if i == len(sub) - 1 else r"\\ \cline{2-3}"
            out.append(f"{name} & {frame} & {cell} {end}")
    out.append(r"\end{tabular}")
    return "\n".join(out) + "\n"


def plot_cross_comparison(result: SweepResult, path: str | Path) -> Path:
    """Accuracy (%) against N MFCC: one line per classifier x frame length, one panel per delta setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deltas = sorted({r["deltas"] for r in result.rows})
    frames = sorted({r["frame_ms"] for r in result.rows})
    classifiers = [c for c in CLASSIFIER_LABELS if any(r["classifier"] == c for r in result.rows)]
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(1, len(frames))))
    styles = {"rf": ("-", "o"), "knn": ("--", "s")}
    titles = {0: "MFCC", 1: "MFCC + delta", 2: "MFCC + delta + delta-delta"}
    fig, axes = plt.subplots(
        1, len(deltas), figsize=(4.2 * len(deltas) + 1.8, 3.6), sharey=True, squeeze=False
    )
    lo = min(100 * r["accuracy"] for r in result.rows)
    for ax, d in zip(axes[0], deltas, strict=True):
        for c in classifiers:
            ls, marker = styles.get(c, ("-.", "^"))
            for colour, f in zip(colours, frames, strict=True):
                pts = sorted(
                    (r["n_mfcc"], 100 * r["accuracy"])
                    for r in result.rows
                    if r["classifier"] == c and r["deltas"] == d and r["frame_ms"] == f
                )
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.plot(
                        xs,
                        ys,
                        ls=ls,
                        marker=marker,
                        ms=4,
                        lw=1.4,
                        color=colour,
                        label=f"{CLASSIFIER_LABELS[c]}, {f:g} ms",
                    )
        ax.set_title(titles.get(d, f"deltas={d}"), fontsize=10)
        ax.set_xlabel("number of MFCC (N)")
        ax.set_xticks(sorted({r["n_mfcc"] for r in result.rows}))
        ax.grid(True, alpha=0.3)
        ax.set_ylim(max(0.0, np.floor(lo - 1.0)), 100.5)
    axes[0][0].set_ylabel("held-out accuracy (%)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8, frameon=False)
    fig.suptitle("Cross-comparison of Random Forest and k-NN over N MFCC and audio frame length", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1 - 1.7 / fig.get_size_inches()[0], 0.95))
    path = Path(path)
    fig.savefig(path, dpi=200)
    plt.close(fig)
    return path


def write_sweep_outputs(result: SweepResult, out_dir: str | Path) -> dict[str, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    columns = [
        "classifier",
        "n_mfcc",
        "deltas",
        "frame_ms",
        "n_features",
        "accuracy",
        "accuracy_red",
        "accuracy_green",
        "n_train",
        "n_test",
        "fit_s",
        "predict_ms_per_frame",
    ]
    paths = {
        "csv": out / "sweep.csv",
        "json": out / "sweep.json",
        "figure": out / "mfcc_cross.png",
        "table": out / "frame_length_table.md",
        "latex": out / "frame_length_table.tex",
    }
    with open(paths["csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in result.rows:
            w.writerow({k: (f"{r[k]:.6f}" if isinstance(r[k], float) else r[k]) for k in columns})
    n = table_n(result)
    deltas0 = min(r["deltas"] for r in result.rows)
    best = result.best()
    paths["json"].write_text(
        json.dumps(
            {"grid": asdict(result.grid), "settings": result.settings, "best": best, "rows": result.rows},
            indent=2,
        )
        + "\n"
    )
    plot_cross_comparison(result, paths["figure"])
    paths["table"].write_text(frame_length_table_markdown(result, n, deltas0))
    paths["latex"].write_text(frame_length_table_latex(result, n, deltas0))
    return paths
