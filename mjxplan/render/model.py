"""A picture of one model file as mjxplan collides it: every convex shape in a colour of its own.

Kautham collides a model's triangles; mjxplan collides one convex hull per shape
and per connected part of a mesh (`formats.meshes`). Where a concave part's hull
fills a space Kautham leaves free (an open box, a table drawn as one closed
mesh), this is where a user sees it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..codecs.clouds import geom_mesh
from ..rotations import quat_to_mat
from ..scene import Geom


def shape_mesh(g: Geom):
    """World-frame trimesh of what `g` collides as (a mesh geom: its convex hull); None for a plane."""
    mesh = geom_mesh(g)
    if mesh is not None:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_mat(g.quat), g.pos
        mesh.apply_transform(T)
    return mesh


def render_model(path, out, scale: float = 1.0) -> tuple[Path, int]:
    """Draw the model file's collision shapes (joints at zero) to `out`; returns the file and the shape count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..formats.models import load_model
    from .scene import _solid, save_figure

    model = load_model(path, scale=scale)
    meshes = [m for m in (shape_mesh(g) for g in model.geoms) if m is not None]
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(111, projection="3d")
    colors = plt.get_cmap("tab20")
    for i, m in enumerate(meshes):
        _solid(ax, m, facecolor=colors(i % 20), edgecolor="0.25", linewidths=0.15, alpha=0.55)
    pts = np.concatenate([m.vertices for m in meshes])
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.05 * float(np.ptp(pts, axis=0).max() or 1.0)
    lo, hi = lo - pad, hi + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(f"{Path(path).name}: {len(meshes)} convex shape{'s' * (len(meshes) != 1)} (what collides)", fontsize=9)
    return save_figure(fig, out), len(meshes)
