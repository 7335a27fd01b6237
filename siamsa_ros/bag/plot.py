"""The position-versus-truth figure of a scored replay (matplotlib, Agg, never global)."""

from __future__ import annotations

from typing import Optional

import numpy as np


def error_line(summary: dict, auc: Optional[float] = None) -> str:
    """One line of a replay's errors: AUC, X / Y / Z median (and Z's p90) against the truth.

    ``summary`` is ``position_errors(...)['summary']`` (m and fractions of range).
    """
    parts = [f'AUC {auc:.3f}'] if auc is not None else []
    if 'x_median_m' in summary:
        parts.append(f"X / Y error median {summary['x_median_m']:.3f} / "
                     f"{summary['y_median_m']:.3f} m")
        parts.append(f"Z error median {100 * summary['z_median_fraction_of_range']:.1f} % / "
                     f"p90 {100 * summary['z_p90_fraction_of_range']:.1f} % of range")
    return ', '.join(parts)


def plot_position_errors(series: dict, out_png: str, title: str = '',
                         subtitle: str = '') -> str:
    """Estimated versus true X, Y, Z and scale over time (the seed paper's real-world figure).

    ``title`` says what ran (the approach, the model); ``subtitle`` its errors
    (:func:`error_line`), on the line after it. Returns the heading written on the figure.
    """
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
    heading = '\n'.join(line for line in (title, subtitle) if line)
    if heading:
        axes[0].set_title(heading, fontsize=9)
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)
    return heading
