"""The loss-curve picture: one readable panel per logged tag."""

from __future__ import annotations

import matplotlib.pyplot as plt

from policies.tokenizer.scalar_log import ScalarLog, curves_figure


def test_sixteen_series_get_a_panel_each_without_a_legend_over_them(tmp_path):
    log = ScalarLog(str(tmp_path), after_step=None)
    tags = [f"train/term_{k:02d}" for k in range(12)] + [f"val/metric_{k}" for k in range(4)]
    for step in range(5):
        log.add(step, {t: (k + 1) * 10.0**-k / (step + 1) for k, t in enumerate(tags)})
    log.add(0, {"lr": 1e-3})  # not a train/ or val/ tag: left out
    fig = curves_figure(log.read())
    used = [ax for ax in fig.axes if ax.lines]
    assert [ax.get_title() for ax in used] == tags  # training first, then validation
    assert all(len(ax.lines) == 1 and ax.get_legend() is None for ax in used)
    assert all(ax.get_yscale() == "log" for ax in used)
    plt.close(fig)
    out = log.plot()
    assert out == str(tmp_path / "loss_curves.png")
    assert open(out, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    empty = curves_figure([])
    assert len(empty.axes) == 1 and not empty.axes[0].lines
    plt.close(empty)
