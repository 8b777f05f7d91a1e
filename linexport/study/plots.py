"""Plots of a sweep (matplotlib): tracked eigenvalues against a parameter, the root locus, a stability map."""

from __future__ import annotations

import numpy as np

from ..errors import MethodError

__all__ = ["plot_modes", "plot_root_locus", "plot_stability_map"]


def _plt():
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        raise MethodError("plots need matplotlib (pip install linexport[study])") from None
    return plt


def _modes(table):
    ok = table[table["error"].isna()]
    return ok, sorted(ok["mode"].dropna().unique())


def plot_modes(sweep, parameter: str, *, upper_half: bool = True, ax=None):
    """Real part and frequency |s|/2π of every tracked mode against ``parameter`` (two stacked axes).

    ``upper_half`` drops the modes whose eigenvalues have Im < 0 (the mirror images of conjugate pairs).
    Returns the figure.
    """
    plt = _plt()
    ok, modes = _modes(sweep.table)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 6)) if ax is None else (ax[0].figure, ax)
    for mode in modes:
        rows = ok[ok["mode"] == mode].sort_values(parameter)
        if upper_half and (rows["imag"] < 0).mean() > 0.5:
            continue
        top.plot(rows[parameter], rows["real"], lw=1.5, label=f"mode {int(mode)}")
        bottom.plot(rows[parameter], rows["frequency_hz"], lw=1.5)
    top.axhline(0.0, color="k", lw=0.7)
    top.set_ylabel("Re s [1/s]")
    bottom.set_ylabel("|s| / 2π [Hz]")
    bottom.set_xlabel(parameter)
    top.legend(fontsize=7, ncol=2)
    top.grid(alpha=0.3)
    bottom.grid(alpha=0.3)
    return fig


def plot_root_locus(sweep, parameter: str, *, ax=None):
    """The eigenvalues of every point in the complex plane, coloured by ``parameter``. Returns the figure."""
    plt = _plt()
    ok, _ = _modes(sweep.table)
    fig, ax = plt.subplots(figsize=(6, 5)) if ax is None else (ax.figure, ax)
    sc = ax.scatter(ok["real"], ok["imag"], c=ok[parameter], s=6, cmap="viridis")
    ax.axvline(0.0, color="k", lw=0.7)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    fig.colorbar(sc, ax=ax, label=parameter)
    ax.grid(alpha=0.3)
    return fig


def plot_stability_map(sweep, x: str, y: str, *, ax=None):
    """For a two-parameter sweep: the largest real part at each point, with its zero contour. Returns the figure."""
    plt = _plt()
    table = sweep.table
    if len(sweep.grid.names) != 2:
        raise MethodError(f"plot_stability_map: needs a two-parameter grid, this one has {sweep.grid.names}")
    worst = table.groupby("point").agg({x: "first", y: "first", "real": "max"})
    xs, ys = np.unique(worst[x]), np.unique(worst[y])
    Z = np.full((ys.size, xs.size), np.nan)
    Z[np.searchsorted(ys, worst[y].to_numpy()), np.searchsorted(xs, worst[x].to_numpy())] = worst["real"].to_numpy()
    fig, ax = plt.subplots(figsize=(6, 5)) if ax is None else (ax.figure, ax)
    lim = np.nanmax(np.abs(Z)) or 1.0
    mesh = ax.pcolormesh(xs, ys, Z, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto")
    if np.nanmin(Z) < 0 < np.nanmax(Z):
        ax.contour(xs, ys, Z, levels=[0.0], colors="k", linewidths=1.2)
    fig.colorbar(mesh, ax=ax, label="max Re s [1/s] (red: unstable)")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    return fig
