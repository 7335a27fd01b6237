"""The position-versus-truth figure of a scored replay (matplotlib, Agg, never global)."""

from __future__ import annotations

import numpy as np


def plot_position_errors(series: dict, out_png: str, title: str = '') -> None:
    """Estimated versus true X, Y, Z and scale over time (the seed paper's real-world figure)."""
    # An Agg canvas on its own figure: the process's matplotlib backend is left alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = series['t_s']
    true, est = np.array(series['true_m']).reshape(-1, 3), np.array(series['estimate_m'])
    est = est.reshape(-1, 3)
    figure = Figure(figsize=(8, 9))
    FigureCanvasAgg(figure)
    axes = figure.subplots(4, 1, sharex=True)
    rows = [('X (m)', true[:, 0], est[:, 0]), ('Y (m)', true[:, 1], est[:, 1]),
            ('Z (m)', true[:, 2], est[:, 2]),
            ('scale', series['true_scale'], series['estimate_scale'])]
    for axis, (label, truth_values, estimate_values) in zip(axes, rows):
        axis.plot(t, truth_values, 'k-', label='truth')
        axis.plot(t, estimate_values, 'r--', label='SiamSA (pinhole)')
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc='best')
    axes[-1].set_xlabel('time (s)')
    if title:
        axes[0].set_title(title)
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)
