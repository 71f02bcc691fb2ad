"""Pictures of a neck policy (report figures 11-16; the original's ``examples/plot_ohc.rs``).

For fixed arm lengths the policy is a map R^2 -> R^2 from the hand goal (relative to the
pivot) to the neck goal, so it can be drawn whole:

- ``distance.png`` (Figs. 11 / 14): ``d = |raw output|``, the neck goal's distance from the
  pivot in units of the total length L, as a surface over a grid of hand goals, zoomed out
  (+-4 m, far outside the training region, where the network extrapolates) and zoomed in
  (the original's grid: x, y = i / 60 for i = -50..50, about +-0.83 m, the surface clipped at
  1.5 L so the trained region's valley stays visible);
- ``direction.png`` (Figs. 12 / 15): the unit direction of the neck goal from the pivot
  (quiver) on the zoomed-in grid;
- ``texture.png`` (Figs. 13 / 16): the texture distortion map. The "original" texture colours
  each hand goal (x, y) by ``|floor((x + y) / w)| mod 3`` (red, green, blue) and white within
  0.01 m of the pivot; the "mapped" texture colours each hand goal by the original texture's
  colour at the predicted neck goal. Smooth stripes mean a smooth policy. The original used
  stripes of one world unit (``w = 1``), which leaves about three stripes in the window;
  ``w`` defaults to 0.1 m here so the distortion is visible.

The training region of the network's side is outlined in every picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stick_mj.infra.atomic import atomic_path
from stick_mj.infra.io_policy import make_output_dir
from stick_mj.planning.neck_policy import NeckPolicy, region

ZOOM_IN = np.arange(-50, 51) / 60.0
"""The original's grid coordinates, m."""
ZOOM_OUT = np.linspace(-4.0, 4.0, 101)
ZOOM_IN_CAP = 1.5
"""The zoomed-in distance surface is clipped here (in units of L) so that the valley of the
trained region is not flattened by the hills outside it."""
COLOURS = np.array([[0.85, 0.2, 0.2], [0.2, 0.7, 0.3], [0.2, 0.35, 0.85]])


def _grid(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y = np.meshgrid(axis, axis)
    return x, y, np.stack([x, y], axis=-1)


def texture(points: np.ndarray, stripe: float) -> np.ndarray:
    """RGB of the striped texture at ``points (..., 2)`` relative to the pivot."""
    band = np.abs(np.floor((points[..., 0] + points[..., 1]) / stripe)).astype(int) % 3
    rgb = COLOURS[band]
    rgb[np.linalg.norm(points, axis=-1) < 0.01] = 1.0
    return rgb


def _outline(ax, policy: NeckPolicy) -> None:
    lo, hi = region(policy.holding, policy.total_length)
    ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], "k--", lw=1,
            label="training region")


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def plot_policy(policy: NeckPolicy, out: str | Path, stripe: float = 0.1) -> list[Path]:
    """Write ``distance.png``, ``direction.png`` and ``texture.png`` into ``out``; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = make_output_dir(out)
    title = f"{policy.holding}-holding network ({policy.activation})"
    origin = np.zeros(2)
    paths = []

    fig = plt.figure(figsize=(12, 5))
    for k, (axis, name, cap) in enumerate([(ZOOM_OUT, "zoomed out", None), (ZOOM_IN, "zoomed in", ZOOM_IN_CAP)]):
        x, y, goals = _grid(axis)
        d = np.linalg.norm(policy.raw(origin, goals), axis=-1)
        if cap is not None:
            d = np.minimum(d, cap)
            name += f", clipped at {cap:g}"
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_surface(x, y, d, cmap="viridis", linewidth=0, antialiased=False)
        ax.set(xlabel="hand goal x - pivot x (m)", ylabel="hand goal y - pivot y (m)",
               zlabel="|neck goal - pivot| / L", title=f"neck-goal distance, {name}")
    fig.suptitle(title)
    paths.append(out / "distance.png")
    _save(fig, paths[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 7))
    x, y, goals = _grid(ZOOM_IN[::4])
    raw = policy.raw(origin, goals)
    unit = raw / np.maximum(np.linalg.norm(raw, axis=-1, keepdims=True), 1e-12)
    ax.quiver(x, y, unit[..., 0], unit[..., 1], np.arctan2(unit[..., 1], unit[..., 0]), cmap="hsv",
              angles="xy", pivot="tail")
    _outline(ax, policy)
    ax.plot(0, 0, "ko", label="pivot")
    ax.set(xlabel="hand goal x - pivot x (m)", ylabel="hand goal y - pivot y (m)", aspect="equal",
           title=f"{title}: direction of the neck goal from the pivot")
    ax.legend(loc="lower left")
    paths.append(out / "direction.png")
    _save(fig, paths[-1])
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    x, y, goals = _grid(ZOOM_IN)
    extent = (ZOOM_IN[0], ZOOM_IN[-1], ZOOM_IN[0], ZOOM_IN[-1])
    for ax, img, name in [(axes[0], texture(goals, stripe), "original"),
                          (axes[1], texture(policy(origin, goals), stripe), "mapped")]:
        ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
        _outline(ax, policy)
        ax.set(xlabel="hand goal x - pivot x (m)", ylabel="hand goal y - pivot y (m)",
               title=f"{name} texture (stripes {stripe:g} m)")
    fig.suptitle(f"{title}: texture distortion map (pivot at the centre)")
    paths.append(out / "texture.png")
    _save(fig, paths[-1])
    plt.close(fig)
    return paths
