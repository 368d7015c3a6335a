"""Software renders (matplotlib, no GPU): input points, each method, ground truth."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from PIL import Image  # noqa: E402  (a dependency of matplotlib)

from .geometry import face_normals, normalize  # noqa: E402

LIGHT = np.array([0.4, -0.8, 0.6]) / np.linalg.norm([0.4, -0.8, 0.6])
BASE_COLOR = np.array([0.62, 0.70, 0.84])


@dataclass
class Panel:
    title: str
    positions: np.ndarray | None = None  # [N, 3], any frame; normalized for display
    faces: np.ndarray | None = None  # [F, 3]; None draws the positions as points
    note: str | None = None  # shown instead of geometry (e.g. "failed")


def to_view(p: np.ndarray) -> np.ndarray:
    """The data is y-up; matplotlib's 3D axes are z-up (a proper rotation)."""
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def _draw(ax, panel: Panel) -> None:
    ax.set_axis_off()
    ax.set_title(panel.title, fontsize=9)
    lim = (-1.0, 1.0)
    ax.set_xlim(lim)
    ax.set_ylim(lim)
    ax.set_zlim(lim)
    ax.set_box_aspect((1, 1, 1), zoom=1.45)
    ax.view_init(elev=20, azim=-60)
    if panel.note is not None or panel.positions is None:
        ax.text2D(0.5, 0.5, panel.note or "", ha="center", va="center", transform=ax.transAxes)
        return
    p = to_view(normalize(panel.positions))
    if panel.faces is None or len(panel.faces) == 0:
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.6, c=p[:, 2], cmap="viridis", depthshade=False, linewidths=0)
        return
    tris = p[np.asarray(panel.faces, dtype=np.int64)]
    # Two-sided Lambert shading: generated windings may be inconsistent.
    shade = 0.25 + 0.75 * np.abs(face_normals(p, panel.faces) @ LIGHT)
    colors = np.clip(shade[:, None] * BASE_COLOR, 0.0, 1.0)
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colors, edgecolors=(0.1, 0.1, 0.15, 0.35), linewidths=0.2))


def render_row(panels: list[Panel], path: Path, title: str | None = None) -> None:
    """One PNG with the panels side by side."""
    fig = plt.figure(figsize=(2.6 * len(panels), 2.9), dpi=100)
    for k, panel in enumerate(panels):
        _draw(fig.add_subplot(1, len(panels), k + 1, projection="3d"), panel)
    if title:
        fig.suptitle(title, fontsize=9, y=0.99)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.84, wspace=0)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    # A 256-colour palette keeps the files small enough to commit.
    image = Image.open(buffer).convert("RGB").quantize(colors=256)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path, optimize=True)
