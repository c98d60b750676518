"""Plots. matplotlib is imported lazily, inside each function."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["plot_bingham_sphere"]


def _view_basis(view: ArrayLike) -> np.ndarray:
    """Orthonormal (e1, e2, e3) with e3 the viewing direction (towards the viewer)."""
    e3 = np.asarray(view, dtype=float)
    if e3.shape != (3,) or not np.all(np.isfinite(e3)) or np.linalg.norm(e3) == 0:
        raise ValueError(f"`view` must be a non-zero finite 3-vector; got {view!r}")
    e3 = e3 / np.linalg.norm(e3)
    helper = np.array([0.0, 0.0, 1.0]) if abs(e3[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, e3)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e3, e1)
    return np.stack([e1, e2, e3])


def _as_samples(samples: ArrayLike) -> np.ndarray:
    """Return ``samples`` as unit vectors of shape (n, 3); name a transposed array as such."""
    from . import _validate

    arr = _validate.as_real_array(samples, "samples")
    if arr.ndim != 2 or arr.shape[1] != 3:
        hint = (
            "; it looks transposed: pass its transpose, one row per point"
            if arr.ndim == 2 and arr.shape[0] == 3
            else ""
        )
        raise ValueError(f"`samples` must have shape (n, 3); got shape {arr.shape}{hint}")
    return _validate.as_unit_vectors(arr, "samples", 3)


def plot_bingham_sphere(
    dist,
    ax=None,
    *,
    samples: ArrayLike | None = None,
    view: ArrayLike | None = None,
    levels: int = 20,
    cmap: str = "viridis",
    resolution: int = 301,
    labels: tuple[str, str, str] = ("x1", "x2", "x3"),
):
    """Orthographic contour plot of a density on the sphere S^2 (like thesis Fig. 2.1).

    The visible hemisphere is shown; by antipodal symmetry it holds the whole
    distribution (a sample ``x`` on the far side is drawn at ``-x``). The principal
    axes are drawn and labelled at their tips (``a1``, ``a2`` and the mode, in the
    order of ``concentrations``); an orientation triad beside the disk shows where the
    coordinate axes of R^3 point (dashed: into the page); the legend sits below the
    disk, off the data.

    Parameters
    ----------
    dist : Bingham
        A distribution with ``dim == 3``, ``logpdf``, ``axes`` and ``mode``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is made if omitted.
    samples : array_like, shape (n, 3), optional
        Unit vectors to overlay.
    view : array_like, shape (3,), optional
        Viewing direction; default is the mode tilted towards the two other axes so
        that all three axes are visible.
    levels : int, optional
        Number of contour levels.
    cmap : str, optional
        Colour map.
    resolution : int, optional
        Grid points per side of the projection disk.
    labels : tuple of 3 str, optional
        Names of the coordinate axes of R^3 for the orientation triad.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into.

    Raises
    ------
    ValueError
        If ``dist.dim != 3``, ``labels`` is not three strings, or ``samples`` is not an
        array of unit vectors of shape ``(n, 3)`` (a transposed one is named as such).
    """
    import matplotlib.pyplot as plt

    if dist.dim != 3:
        raise ValueError(f"plot_sphere needs a distribution on S^2 (dim 3); got dim {dist.dim}")
    if len(labels) != 3 or not all(isinstance(t, str) for t in labels):
        raise ValueError(f"`labels` must be three strings; got {labels!r}")
    if samples is not None:
        samples = _as_samples(samples)
    axes_vec = dist.axes
    if view is None:
        view = axes_vec[:, 2] + 0.45 * axes_vec[:, 1] + 0.3 * axes_vec[:, 0]
    basis = _view_basis(view)
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    u = np.linspace(-1.0, 1.0, resolution)
    uu, vv = np.meshgrid(u, u)
    inside = uu**2 + vv**2 <= 1.0
    ww = np.sqrt(np.clip(1.0 - uu**2 - vv**2, 0.0, None))
    pts = uu[..., None] * basis[0] + vv[..., None] * basis[1] + ww[..., None] * basis[2]
    pts /= np.linalg.norm(pts, axis=-1, keepdims=True)
    dens = np.full(uu.shape, np.nan)
    dens[inside] = dist.pdf(pts[inside])
    cs = ax.contourf(uu, vv, dens, levels=levels, cmap=cmap)
    ax.figure.colorbar(cs, ax=ax, shrink=0.8, label="density (surface measure)")
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="k", lw=0.8)
    names = ("a1", "a2", "mode")
    for i, color in zip(range(3), ("tab:purple", "tab:purple", "tab:red"), strict=True):
        a = axes_vec[:, i]
        if a @ basis[2] < 0:
            a = -a
        p = basis[:2] @ a
        ax.plot([0, p[0]], [0, p[1]], color=color, lw=2, label="mode axis" if i == 2 else None)
        r = float(np.hypot(p[0], p[1]))
        at = 1.12 * p / r if r > 0.05 else p + 0.05  # on the axis' line, outside the disk
        ax.annotate(names[i], (at[0], at[1]), ha="center", va="center", color=color,
                    fontsize="small")
    # orientation triad of the coordinate axes, left of the disk (off the data)
    origin = np.array([-1.32, -0.85])
    for k, name in enumerate(labels):
        e = np.eye(3)[k]
        q = 0.22 * (basis[:2] @ e)
        style = "-" if e @ basis[2] >= 0 else "--"
        ax.annotate("", origin + q, origin,
                    arrowprops={"arrowstyle": "->", "lw": 1.0, "ls": style, "color": "0.3"})
        ax.annotate(name, origin + 1.25 * q, ha="center", va="center", fontsize="x-small",
                    color="0.2")
    if samples is not None:
        s = samples
        s = np.where((s @ basis[2])[:, None] < 0, -s, s)
        p = s @ basis[:2].T
        ax.scatter(p[:, 0], p[:, 1], s=3, color="gold", alpha=0.6, label="samples")
    ax.set_aspect("equal")
    ax.set_xlim(-1.6, 1.25)
    ax.set_ylim(-1.2, 1.2)
    ax.set_axis_off()
    ax.set_title("view along " + np.array2string(np.round(basis[2], 2), separator=", "),
                 fontsize="small")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize="small",
              frameon=False)
    return ax
