"""Plot of a design matrix (matplotlib)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def plot_design_matrix(design: pd.DataFrame, *, ax=None, normalise: bool = True):
    """Show the design matrix as an image: regressors across, time down.

    Parameters
    ----------
    design : DataFrame of shape (n_times, k)
        From :func:`nirsflow.glm.make_design_matrix` (index: time in seconds).
    ax : matplotlib Axes, optional
        Where to draw; a new figure if None.
    normalise : bool, default=True
        Scale each column to a maximum absolute value of 1.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    values = design.to_numpy(float)
    if normalise:
        peak = np.abs(values).max(axis=0)
        values = values / np.where(peak > 0, peak, 1.0)
    if ax is None:
        fig, ax = plt.subplots(figsize=(max(4.0, 0.45 * design.shape[1] + 2.0), 6.0))
    else:
        fig = ax.figure
    t = design.index.to_numpy(float)
    ax.imshow(
        values, aspect="auto", cmap="gray", interpolation="nearest",
        extent=(-0.5, design.shape[1] - 0.5, t[-1], t[0]),
    )
    ax.set_xticks(range(design.shape[1]))
    ax.set_xticklabels(design.columns, rotation=60, ha="right")
    ax.set_ylabel("time (s)")
    ax.set_title("design matrix")
    fig.tight_layout()
    return fig
