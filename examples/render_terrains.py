"""Render every terrain at a few levels, and the whole curriculum grid, into ``docs/terrains/``.

    python examples/render_terrains.py [--out docs/terrains] [--seed 0] [--levels 0 4 9]

Writes ``training.png`` (the six training terrains), ``ood.png`` (the nine out-of-domain ones),
``stones_profile.png`` (a cut through the stones at levels 0 and 9) and ``curriculum.png`` (the
default training grid). Heights are colour maps in metres; each tile has its own colour scale.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxloco import terrain  # noqa: E402

CMAP = "terrain"


def _min_pool(h, pixels):
    """``h`` reduced to at most ``pixels`` per side by the minimum of each block, so that gaps a
    few nodes wide stay visible (a plain stride or nearest-neighbour drops them)."""
    f = max(1, -(-max(h.shape) // pixels))
    nx, ny = (-(-d // f) * f for d in h.shape)
    padded = np.pad(h, ((0, nx - h.shape[0]), (0, ny - h.shape[1])), mode="edge")
    return padded.reshape(nx // f, f, ny // f, f).min(axis=(1, 3))


def _max3(h):
    """The maximum over each node's 3 x 3 neighbourhood (edges mirrored), in numpy alone."""
    p = np.pad(h, 1, mode="symmetric")
    n, m = h.shape
    return np.max([p[i:i + n, j:j + m] for i in range(3) for j in range(3)], axis=0)


def _tiles(key, names, levels, config):
    grid = terrain.build_grid(key, config, types=names, levels=levels)
    return [
        [np.asarray(terrain.tile_heights(grid, r, c)) for c in range(len(names))]
        for r in range(len(levels))
    ]


def render_family(key, names, levels, config, path, title):
    """One figure: a row per level, a column per terrain; x up the page as in the grid."""
    tiles = _tiles(key, names, levels, config)
    half = config.tile_size / 2
    fig, axes = plt.subplots(
        len(levels),
        len(names),
        figsize=(1.9 * len(names), 1.95 * len(levels)),
        squeeze=False,
        layout="constrained",
    )
    for r, level in enumerate(levels):
        for c, name in enumerate(names):
            ax = axes[r, c]
            im = ax.imshow(
                _min_pool(tiles[r][c], 96).T,
                origin="lower",
                cmap=CMAP,
                extent=(-half, half, -half, half),
                interpolation="nearest",
            )
            cb = fig.colorbar(im, ax=ax, shrink=0.75, pad=0.02)
            cb.ax.tick_params(labelsize=6)
            ax.set_xticks([-half, 0, half])
            ax.set_yticks([-half, 0, half])
            ax.tick_params(labelsize=6)
            if r == 0:
                ax.set_title(name, fontsize=8)
            if c == 0:
                ax.set_ylabel(f"level {level}\ny (m)", fontsize=7)
            if r == len(levels) - 1:
                ax.set_xlabel("x (m)", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def render_stones_profile(key, config, path):
    """Heights along x through a row of stones at levels 0 and 9 (node samples as dots)."""
    levels = (0, config.num_levels - 1)
    tiles = _tiles(key, ("stones",), levels, config)
    n = tiles[0][0].shape[0]
    s = config.horizontal_scale
    x = (np.arange(n) - (n - 1) / 2) * s
    fig, axes = plt.subplots(2, 1, figsize=(8, 4), sharex=True, layout="constrained")
    for ax, level, row in zip(axes, levels, tiles, strict=True):
        t = row[0]
        # the line along x with the most stone nodes (level 0's notches read as gaps), off the
        # platform and off the tile's edge (where cut gaps are filled)
        gaps = (t < -0.5) | (t < _max3(t) - 0.005)
        score = (~gaps).sum(axis=0) * (np.abs(x) > config.platform_size / 2)
        score[:4] = score[-4:] = 0
        j = int(np.argmax(score))
        ax.plot(x, t[:, j], "-", lw=0.8)
        ax.plot(x, t[:, j], ".", ms=2)
        ax.set_ylabel(f"level {level}\nz (m)", fontsize=8)
        ax.set_ylim(-1.05, 0.2)
        ax.set_xlim(x[0], x[-1])
        ax.grid(alpha=0.3)
        ax.set_title(f"stones, y = {x[j]:+.3f} m", fontsize=8)
    axes[-1].set_xlabel("x (m) from the tile centre", fontsize=8)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def render_grid(key, config, path, pixel=0.2):
    """The whole curriculum grid (block minima ``pixel`` m apart)."""
    stride = max(1, round(pixel / config.horizontal_scale))
    grid = terrain.build_grid(key, config)
    h = _min_pool(np.asarray(grid.heights), -(-max(grid.heights.shape) // stride))
    s = config.horizontal_scale * stride
    ox, oy = np.asarray(grid.origin_xy)
    extent = (ox, ox + (h.shape[0] - 1) * s, oy, oy + (h.shape[1] - 1) * s)
    fig, ax = plt.subplots(figsize=(10, 6.2), layout="constrained")
    im = ax.imshow(
        h.T, origin="lower", cmap=CMAP, extent=extent, interpolation="nearest", vmin=-1.0, vmax=1.0
    )
    fig.colorbar(im, ax=ax, label="height (m), clipped to [-1, 1]", shrink=0.8)
    o = np.asarray(grid.tile_origins)
    ax.plot(o[..., 0].ravel(), o[..., 1].ravel(), "k+", ms=4)
    ax.set_xticks(o[:, 0, 0], [f"L{v}" for v in grid.levels], fontsize=7)
    ax.set_yticks(o[0, :, 1], grid.type_names, fontsize=7)
    ax.set_xlabel("x: level (tile centres, 8 m apart)")
    ax.set_title(
        f"training grid {grid.heights.shape[0]} x {grid.heights.shape[1]} nodes "
        f"({config.horizontal_scale} m), + = spawn points",
        fontsize=9,
    )
    fig.savefig(path, dpi=72)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/terrains"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 4, 9])
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    key = jax.random.key(args.seed)
    cfg = terrain.TRAINING
    levels = tuple(args.levels)
    render_family(
        key,
        terrain.TRAINING_TYPES,
        levels,
        cfg,
        args.out / "training.png",
        f"training terrains ({cfg.tile_size:g} m tiles, {cfg.horizontal_scale * 100:g} cm cells)",
    )
    render_family(
        key,
        terrain.OOD_TYPES,
        levels,
        terrain.EVALUATION,
        args.out / "ood.png",
        "out-of-domain evaluation terrains",
    )
    render_stones_profile(key, cfg, args.out / "stones_profile.png")
    render_grid(key, cfg, args.out / "curriculum.png")
    for p in sorted(args.out.glob("*.png")):
        print(f"{p}  {p.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
