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
        """Draws every ``train/`` and ``val/`` loss curve into a PNG (matplotlib Agg)."""
        self.flush()
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        series: dict[str, tuple[list, list]] = {}
        for r in self.read():
            if r["tag"].startswith(("train/", "val/")):
                xs, ys = series.setdefault(r["tag"], ([], []))
                xs.append(r["step"])
                ys.append(r["value"])
        fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
        for tag, (xs, ys) in sorted(series.items()):
            ax = a if tag.startswith("train/") else b
            if all(y > 0 for y in ys):
                ax.semilogy(xs, ys, label=tag)
            else:
                ax.plot(xs, ys, label=tag)
        for ax, title in ((a, "training losses"), (b, "validation metrics")):
            ax.set_title(title)
            ax.set_xlabel("step")
            ax.grid(alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=7)
        fig.tight_layout()
        out = path or os.path.join(self.run_dir, CURVES_PNG)
        tmp = out + ".tmp.png"
        fig.savefig(tmp, dpi=90)
        plt.close(fig)
        os.replace(tmp, out)
        return out
