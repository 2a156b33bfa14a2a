"""Writing a vision evaluation: the paper's table (Markdown), report.json and the CSVs."""

from __future__ import annotations

import csv
import json
from pathlib import Path


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def markdown_report(report: dict) -> str:
    sources = report["sources"]
    methods = list(sources[0]["accuracy"]) if sources else []
    lines = ["### Classification accuracy of vision-based approaches (unavailable counted as wrong)", ""]
    lines.append("| Classification method | " + " | ".join(s["name"] for s in sources) + " |")
    lines.append("|---|" + "---|" * len(sources))
    for m in methods:
        cells = [_pct(s["accuracy"][m]["overall"]["accuracy"]) for s in sources]
        lines.append(f"| {method_label(m)} | " + " | ".join(cells) + " |")
    for s in sources:
        lines += ["", f"#### {s['name']} ({s['kind']}, {s['n_items']} items)", ""]
        lines.append("| Method | red | green | overall | unavailable | n (red/green) |")
        lines.append("|---|---|---|---|---|---|")
        for m, a in s["accuracy"].items():
            lines.append(
                f"| {method_label(m)} | {_pct(a['red']['accuracy'])} | {_pct(a['green']['accuracy'])} | "
                f"{_pct(a['overall']['accuracy'])} | {a['overall']['unavailable']} | "
                f"{a['red']['n']}/{a['green']['n']} |"
            )
        if s["detection"]:
            lines += [
                "",
                "| Detector | boxes (height at 1080p) | precision | recall | mAP50 | mAP50-95 | boxes "
                "| mean detect ms |",
                "|---|---|---|---|---|---|---|---|",
            ]
            for d, v in s["detection"].items():
                ms = s["detect_ms"].get(d)
                rows = [("all", v)] + list(s.get("detection_by_size", {}).get(d, {}).items())
                for bucket, b in rows:
                    lines.append(
                        f"| {d} | {bucket} | {b['precision']:.3f} | {b['recall']:.3f} | {b['mAP50']:.3f} | "
                        f"{b.get('mAP50-95', 0.0):.3f} | {b['n_boxes']} | "
                        f"{'-' if ms is None or bucket != 'all' else f'{ms:.1f}'} |"
                    )
            if s.get("n_other_boxes"):
                lines += ["", f"{s['n_other_boxes']} boxes of other classes (not the signal) were left out."]
    return "\n".join(lines) + "\n"


def method_label(key: str) -> str:
    if key.startswith("single+hsv[") and key.endswith("]"):
        return f"Single-class YOLO + HSV ({key[len('single+hsv[') : -1]})"
    return {"multi": "Multi-class YOLO (red/green)"}.get(key, key)


def write_outputs(out_dir: Path, report: dict, rows: list[dict]) -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"report": out_dir / "report.json", "markdown": out_dir / "table.md"}
    paths["report"].write_text(json.dumps(report, indent=2) + "\n")
    paths["markdown"].write_text(markdown_report(report))
    acc_path = out_dir / "accuracy.csv"
    with open(acc_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["source", "method", "class", "n", "correct", "unavailable", "accuracy"])
        for s in report["sources"]:
            for m, a in s["accuracy"].items():
                for cls, v in a.items():
                    w.writerow([s["name"], m, cls, v["n"], v["correct"], v["unavailable"], v["accuracy"]])
    paths["accuracy_csv"] = acc_path
    det_path = out_dir / "detection.csv"
    with open(det_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["source", "detector", "class", "n_gt", "precision", "recall", "AP50", "tp", "fp", "fn"])
        for s in report["sources"]:
            for d, v in s["detection"].items():
                for cls, c in v["per_class"].items():
                    w.writerow(
                        [
                            s["name"],
                            d,
                            cls,
                            c["n_gt"],
                            c["precision"],
                            c["recall"],
                            c["AP50"],
                            c["tp"],
                            c["fp"],
                            c["fn"],
                        ]
                    )
                w.writerow(
                    [s["name"], d, "mean", v["n_boxes"], v["precision"], v["recall"], v["mAP50"], "", "", ""]
                )
    paths["detection_csv"] = det_path
    items_path = out_dir / "items.csv"
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with open(items_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    paths["items_csv"] = items_path
    return paths
