"""Training scalars: TensorBoard event files, a JSON-lines file, a CSV twin, and a PNG of curves.

Scalars go to ``<run>/tb/`` (``tensorboard --logdir <run>/tb``; written when the ``tensorboard``
package is installed, as it is with haoi), ``scalars.jsonl`` (one ``{"step", "tag", "value"}``
object a line) and ``scalars.csv``; all are appended to across resumes (TensorBoard purges the
steps of an interrupted run that are about to be redone).
"""

from __future__ import annotations

import json
import os

TENSORBOARD_DIR = "tb"
SCALARS_JSONL = "scalars.jsonl"
SCALARS_CSV = "scalars.csv"
CURVES_PNG = "loss_curves.png"


class ScalarLog:
    """Appends scalars to ``<run>/scalars.jsonl`` and ``<run>/scalars.csv``.

    Args:
        run_dir: the run directory.
        after_step: on resume, drop logged entries after this step (they belong to the
            interrupted part of the run and are about to be redone).
    """

    def __init__(self, run_dir: str, after_step: int | None = None):
        self.run_dir = run_dir
        self.jsonl = os.path.join(run_dir, SCALARS_JSONL)
        self.csv = os.path.join(run_dir, SCALARS_CSV)
        rows = [r for r in self.read() if after_step is None or r["step"] <= after_step]
        with open(self.jsonl, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
        with open(self.csv, "w") as f:
            f.write("step,tag,value\n")
            f.writelines(f"{r['step']},{r['tag']},{r['value']}\n" for r in rows)
        self._tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # tensorboard is optional: the JSONL/CSV logs stay
            return
        purge = None if after_step is None else after_step + 1
        self._tb = SummaryWriter(os.path.join(run_dir, TENSORBOARD_DIR), purge_step=purge)

    def read(self) -> list[dict]:
        """Every logged row (empty when none)."""
        if not os.path.isfile(self.jsonl):
            return []
        with open(self.jsonl) as f:
            return [json.loads(line) for line in f if line.strip()]

    def add(self, step: int, scalars: dict[str, float]) -> None:
        """Logs ``tag -> value`` at ``step``."""
        with open(self.jsonl, "a") as fj, open(self.csv, "a") as fc:
            for tag, value in scalars.items():
                fj.write(json.dumps({"step": int(step), "tag": tag, "value": float(value)}) + "\n")
                fc.write(f"{int(step)},{tag},{float(value)}\n")
                if self._tb is not None:
                    self._tb.add_scalar(tag, float(value), int(step))

    def flush(self) -> None:
        """Writes pending TensorBoard events to disk."""
        if self._tb is not None:
            self._tb.flush()

    def plot(self, path: str | None = None) -> str:
        """Draws every ``train/`` and ``val/`` curve into a PNG (matplotlib Agg), one small panel
        a tag (:func:`curves_figure`); returns its path (default ``<run>/loss_curves.png``)."""
        self.flush()
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = curves_figure(self.read())
        out = path or os.path.join(self.run_dir, CURVES_PNG)
        from haoi_envs.atomic import atomic_write

        atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=90, format="png"), suffix=".png")
        plt.close(fig)
        return out


PANEL_COLUMNS = 4
"""Panels a row in :func:`curves_figure`."""


def curves_figure(rows: list[dict]):
    """A matplotlib figure of the ``train/`` and ``val/`` scalars: one panel per tag, titled with
    it (training first, its total leading, then validation; a log axis where every value is
    positive), so no curve hides another and no legend covers them.

    Args:
        rows: ``{"step", "tag", "value"}`` dicts, as :meth:`ScalarLog.read` returns.

    Returns:
        The ``matplotlib.figure.Figure`` (one empty panel, "no scalars yet", when none).
    """
    import math

    import matplotlib.pyplot as plt

    series: dict[str, tuple[list, list]] = {}
    for r in rows:
        if r["tag"].startswith(("train/", "val/")):
            xs, ys = series.setdefault(r["tag"], ([], []))
            xs.append(r["step"])
            ys.append(r["value"])
    tags = sorted(series, key=lambda t: (not t.startswith("train/"), not t.endswith("/total"), t))
    cols = max(1, min(PANEL_COLUMNS, len(tags)))
    nrows = max(1, math.ceil(len(tags) / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.4 * nrows), squeeze=False)
    flat = list(axes.ravel())
    for ax, tag in zip(flat, tags, strict=False):
        xs, ys = series[tag]
        colour = "tab:blue" if tag.startswith("train/") else "tab:orange"
        ax.plot(xs, ys, color=colour, marker="." if len(xs) < 20 else None)
        if all(y > 0 for y in ys):
            ax.set_yscale("log")
        ax.set_title(tag, fontsize=9)
        ax.tick_params(which="both", labelsize=7)
        ax.grid(alpha=0.3)
    for ax in flat[len(tags) :]:
        ax.axis("off")
    if not tags:
        flat[0].text(0.5, 0.5, "no scalars yet", ha="center", va="center")
    for ax in axes[-1]:
        ax.set_xlabel("step", fontsize=8)
    fig.suptitle("training (blue) and validation (orange) scalars", fontsize=10)
    fig.tight_layout()
    return fig
