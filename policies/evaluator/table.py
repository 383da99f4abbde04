"""The report's files: ``table.md`` (the paper's Table 1 and Table 2 layouts), ``results.json``
and ``comparison.png``, each written atomically."""

from __future__ import annotations

import json
import os

import numpy as np

from haoi_envs.atomic import atomic_write
from policies.checkpoints import write_text_atomic

TABLE1 = (
    ("FID ↓", "fid"),
    ("Diversity →", "diversity"),
    ("Diversity (Eucl.) →", "diversity_euclidean"),
    ("MModality", "mmodality"),
    ("MMDist ↓", "mmdist"),
    ("R@1 ↑", "r_precision_top1"),
    ("R@2 ↑", "r_precision_top2"),
    ("R@3 ↑", "r_precision_top3"),
    ("IV cm³", "iv_cm3"),
    ("Pen. cm³ ↓", "penetration_cm3"),
    ("ADE mm ↓", "ade_mm"),
    ("FDE mm ↓", "fde_mm"),
    ("wrist ADE mm ↓", "wrist_ade_mm"),
    ("wrist FDE mm ↓", "wrist_fde_mm"),
    ("CUC", "cuc"),
    ("Physics ↑", "physics_success"),
)
"""Table 1 (generation) columns: header, results key."""
TABLE2 = (
    ("FID ↓", "fid"),
    ("Diversity →", "diversity"),
    ("ADE mm ↓", "ade_mm"),
    ("FDE mm ↓", "fde_mm"),
)
"""Table 2 (prediction | interpolation) columns, per task."""


def cell(entry: dict | None, digits: int = 3) -> str:
    """``mean ± interval`` of a results entry, or ``-``."""
    if not entry or entry.get("mean") is None or not np.isfinite(entry["mean"]):
        return "-"
    m, h = entry["mean"], entry.get("interval", 0.0)
    return f"{m:.{digits}f} ± {h:.{digits}f}" if h else f"{m:.{digits}f}"


def markdown(results: dict) -> str:
    """The two tables (and the per-category ADE) as Markdown."""
    tasks = results["tasks"]
    lines = [f"# Evaluation on {results['test_sequences']} held-out test sequences", ""]
    ev = results.get("evaluator", {})
    sep = ev.get("separation", {})
    if sep:
        lines.append(
            f"Evaluator `{ev.get('path')}` (step {ev.get('step')}), its own separation on the "
            f"val split: R@1 {sep.get('r_precision_top1', float('nan')):.3f}, R@3 "
            f"{sep.get('r_precision_top3', float('nan')):.3f}, MMDist matched "
            f"{sep.get('mmdist', float('nan')):.3f} vs mismatched "
            f"{sep.get('mmdist_mismatched', float('nan')):.3f}."
        )
        lines.append("")
    reps = results["config"]["replications"]
    lines.append(
        f"Mean ± 95% interval over {reps} replications (1.96 std / sqrt(n)); IV, "
        "penetration and physics success over the motions of the first replication. "
        "Diversity is the appendix's cosine form; Diversity (Eucl.) the text-to-motion form "
        "over 300 pairs. Real's FID compares the test motions with as many training motions "
        "(drawn anew each replication): the shift that held-out objects leave. In Table 2, "
        "FID and Diversity read whole motions, known frames included; ADE and FDE only the "
        "predicted frames. Physics: the motion replayed with the object moved only through "
        "contact ends within the task tolerance of the real motion's final joint value."
    )
    lines.append("")
    if "generation" in tasks:
        lines += ["## Table 1: generation", ""]
        lines.append("| Methods | " + " | ".join(h for h, _ in TABLE1) + " |")
        lines.append("|---" * (len(TABLE1) + 1) + "|")
        for name, row in tasks["generation"].items():
            lines.append(f"| {name} | " + " | ".join(cell(row.get(k)) for _, k in TABLE1) + " |")
        extra = {
            k: v for k, v in tasks["generation"].get("Real", {}).items() if k.startswith("cuc (")
        }
        for k, v in extra.items():
            lines.append("")
            lines.append(f"Real tokens' {k}: {cell(v)}")
        lines.append("")
    two = [t for t in ("prediction", "interpolation") if t in tasks]
    if two:
        lines += ["## Table 2: " + " | ".join(two), ""]
        heads = [f"{t[:5]}. {h}" for t in two for h, _ in TABLE2]
        lines.append("| Methods | " + " | ".join(heads) + " |")
        lines.append("|---" * (len(heads) + 1) + "|")
        names = list(dict.fromkeys(n for t in two for n in tasks[t]))
        for name in names:
            cells = [cell(tasks[t].get(name, {}).get(k)) for t in two for _, k in TABLE2]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    pc = results.get("per_category", {})
    for task, cats in pc.items():
        names = list(dict.fromkeys(n for c in cats.values() for n in c if n != "Real"))
        lines += [f"## {task}: ADE (mm) per category, first replication", ""]
        lines.append("| category | " + " | ".join(names) + " |")
        lines.append("|---" * (len(names) + 1) + "|")
        for c, rows in cats.items():
            vals = [f"{rows[n]['ade_mm']:.1f}" if n in rows else "-" for n in names]
            lines.append(f"| {c} | " + " | ".join(vals) + " |")
        lines.append("")
    checks = target_checks(results)
    if checks:
        lines += ["## Targets (the evaluation issue's)", ""]
        lines += [f"- {c}" for c in checks]
        lines.append("")
    t = results.get("timings", {})
    if "total_s" in t:
        lines.append(f"Whole evaluation: {t['total_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def target_checks(results: dict) -> list[str]:
    """Per language-model row and task: does it beat every baseline on FID, MMDist, ADE and
    FDE, and is its Diversity within 10% of Real's? One line each, with the numbers."""
    lm = set(results.get("lm_runs", {}))
    out = []
    for task, rows in results["tasks"].items():
        base = {n: r for n, r in rows.items() if n not in lm and n != "Real"}
        for name in [n for n in rows if n in lm]:
            row = rows[name]
            for key in ("fid", "mmdist", "ade_mm", "fde_mm"):
                if key not in row:
                    continue
                others = {n: r[key]["mean"] for n, r in base.items() if key in r}
                if not others:
                    continue
                best = min(others, key=others.__getitem__)
                ok = row[key]["mean"] < others[best]
                out.append(
                    f"{task}, {name}, {key}: {row[key]['mean']:.3f} against the best baseline "
                    f"{best} {others[best]:.3f}: {'beats every baseline' if ok else 'MISSED'}"
                )
            for key in ("diversity", "diversity_euclidean"):
                real = rows.get("Real", {}).get(key)
                if not real or key not in row or real["mean"] <= 0:
                    continue
                rel = row[key]["mean"] / real["mean"]
                verdict = "within 10%" if abs(rel - 1) <= 0.1 else "MISSED"
                out.append(
                    f"{task}, {name}, {key}: {row[key]['mean']:.3f} = {rel:.3f} of "
                    f"Real's {real['mean']:.3f}: {verdict}"
                )
    return out


def plot(results: dict, path: str) -> str:
    """Bars of FID, MMDist and ADE per row and task (with intervals), PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(results["tasks"])
    metrics = (
        ("fid", "FID (lower is better)"),
        ("mmdist", "MMDist (lower is better)"),
        ("ade_mm", "ADE, mm (lower is better)"),
    )
    fig, axes = plt.subplots(len(tasks), 3, figsize=(14, 3.4 * len(tasks)), squeeze=False)
    for i, task in enumerate(tasks):
        rows = results["tasks"][task]
        for k, (key, title) in enumerate(metrics):
            ax = axes[i, k]
            names = [n for n in rows if key in rows[n]]
            means = [rows[n][key]["mean"] for n in names]
            errs = [rows[n][key]["interval"] for n in names]
            ax.barh(range(len(names)), means, xerr=errs, color="tab:blue", alpha=0.8)
            ax.set_yticks(range(len(names)), names, fontsize=8)
            ax.invert_yaxis()
            ax.set_title(f"{task}: {title}", fontsize=9)
            ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"), suffix=".png")
    plt.close(fig)
    return path


def write_outputs(out: str, results: dict) -> dict[str, str]:
    """Writes ``results.json``, ``table.md`` and ``comparison.png`` into ``out``."""
    from policies.evaluator.report import PLOT_FILE, RESULTS_FILE, TABLE_FILE

    os.makedirs(out, exist_ok=True)
    paths = {
        k: os.path.join(out, f)
        for k, f in (("results", RESULTS_FILE), ("table", TABLE_FILE), ("plot", PLOT_FILE))
    }
    write_text_atomic(paths["results"], json.dumps(results, indent=2, default=_json_default))
    write_text_atomic(paths["table"], markdown(results))
    plot(results, paths["plot"])
    return paths


def _json_default(o):
    if isinstance(o, np.integer | np.floating):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
