"""Pits as MuJoCo builds them: openings, a foot dropped on them, and a cross-section figure.

Measures, on the CPU, what ``jaxloco.terrain``'s "Pits as built" rests on:

* slots: a run of ``n`` pit nodes 1 m deep between flat ground, at several cell sizes: the
  opening MuJoCo builds (``mj_ray`` 1 cm below the top), where a 2 cm sphere carrying a quarter
  of the A1 (3.1 kg) dropped on its middle comes to rest (MuJoCo C; MJX on the CPU with
  ``--mjx``), and whether it comes out when pulled up with twice its weight;
* terrains: every terrain with pits at every level, at the default resolution: the nominal gap,
  the openings as built on the lines that cross its gaps (min and max) and the sphere's rest
  depth on the first gap past the platform;
* ``docs/terrains/slot_cross_section.png``: the stones' slots as built (before and after).

Writes ``bench/results/pits.md`` and the figure. Usage::

    JAX_PLATFORMS=cpu python bench/pits.py [--mjx] [--scales 0.05 0.02 0.01] [--no-figure]
"""

from __future__ import annotations

import argparse
import datetime
import functools
import inspect
import sys
from pathlib import Path

import jax
import mujoco
import numpy as np
from scipy import ndimage

from jaxloco import terrain

OUT = Path(__file__).parent / "results" / "pits.md"
FIGURE = Path(__file__).parent.parent / "docs" / "terrains" / "slot_cross_section.png"
RADIUS, MASS = 0.02, 3.1  # the A1's foot sphere; a quarter of the robot
PIT_TERRAINS = ("stones", "stones_rough", "stones_stairs_up", "stones_stairs_down",
                "small_stones", "beams", "pallets", "circles", "pits", "gaps")


def model_of(h: np.ndarray, s: float) -> mujoco.MjModel:
    """A heightfield of ``h`` (node (0, 0) at the world origin) and a free foot sphere."""
    hf = terrain.to_hfield(terrain.grid_from_heights(h, horizontal_scale=s))
    asset, geom = terrain.hfield_mjcf(hf)
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="0.002"/><asset>{asset}</asset><worldbody>{geom}'
        '<body name="foot" pos="0 0 5"><freejoint/>'
        f'<geom type="sphere" size="{RADIUS}" mass="{MASS}"/></body></worldbody></mujoco>'
    )
    terrain.write_hfield_data(model, hf)
    return model


EPS = 1e-6  # m: rays this far off the node lines, which are the triangles' edges


def surface(model, points_xy) -> np.ndarray:
    """The terrain's height under each point (``mj_ray`` from above, the foot excluded; a ray
    exactly on a triangle's edge may slip through it, so each is moved ``EPS`` off)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    for x, y in points_xy:
        dist = mujoco.mj_ray(model, data, np.array([x + EPS, y + EPS, 10.0]),
                             np.array([0.0, 0.0, -1.0]),
                             None, 1, 1, np.zeros(1, np.int32))
        out.append(10.0 - dist)
    return np.array(out)


def opening(u, z, top_left, top_right, below=0.01) -> float:
    """Width of the hole where the surface ``z(u)`` has dropped ``below`` under each side's top."""
    left = u[np.flatnonzero(z < top_left - below)[0]]
    right = u[np.flatnonzero(z < top_right - below)[-1]]
    return float(right - left + (u[1] - u[0]))


def drop(model, xy, z0, steps=750, pull=False):
    """Rest height of the sphere's bottom after ``steps`` (1.5 s); with ``pull``, then whether
    twice its weight upwards for 0.5 s lifts it back above ``z0``."""
    data = mujoco.MjData(model)
    data.qpos[:3] = [xy[0], xy[1], z0 + RADIUS + 0.005]
    mujoco.mj_step(model, data, nstep=steps)
    rest = data.qpos[2] - RADIUS
    if not pull:
        return rest, None
    data.xfrc_applied[1, 2] = 2 * MASS * 9.81
    mujoco.mj_step(model, data, nstep=250)
    return rest, bool(data.qpos[2] - RADIUS > z0)


def mjx_drop(model, xy, z0, steps=750) -> float:
    """``drop`` in MJX (impl="jax", on whatever device JAX runs)."""
    from mujoco import mjx

    mx = mjx.put_model(model, impl="jax")
    d = mjx.make_data(mx)
    d = d.replace(qpos=d.qpos.at[:3].set(jax.numpy.array([xy[0], xy[1], z0 + RADIUS + 0.005])))
    d = jax.jit(lambda d: jax.lax.fori_loop(0, steps, lambda _, d: mjx.step(mx, d), d))(d)
    return float(d.qpos[2]) - RADIUS


def slot_profile(s: float, n: int, depth: float = 1.0, ground: int = 12) -> np.ndarray:
    """``(nx, 5)`` heights: ``n`` pit nodes ``depth`` deep between ``ground`` flat nodes."""
    line = np.array([0.0] * ground + [-depth] * n + [0.0] * ground, np.float32)
    return np.repeat(line[:, None], 5, 1)


def bench_slots(scales, with_mjx: bool) -> list[str]:
    rows = []
    for s in scales:
        for n in range(1, 7):
            h = slot_profile(s, n)
            model = model_of(h, s)
            a, b = 12, 12 + n
            u = np.arange((a - 1) * s, b * s + 1e-9, 2.5e-4)
            z = surface(model, [(v, 2 * s) for v in u])
            built = opening(u, z, 0.0, 0.0)
            xy = ((a + b - 1) / 2 * s, 2 * s)
            rest, out = drop(model, xy, 0.0, pull=True)
            m = f"{-mjx_drop(model, xy, 0.0) * 100:.1f} cm" if with_mjx and n <= 4 else ""
            rows.append(f"| {s * 100:g} | {n} | {(n + 1) * s * 100:.1f} | {built * 100:.2f} "
                        f"| {-rest * 100:.1f} cm | {m} | {'yes' if out else 'no'} |")
    return rows


def _lerp(ramp, d):
    return ramp[0] + (ramp[1] - ramp[0]) * d


def _default(name, param):
    return inspect.signature(terrain.GENERATORS[name]).parameters[param].default


def nominal_gaps(name, d):
    if name == "beams":
        return [_default(name, "pitch") - _lerp(_default(name, "width"), d)]
    if name == "pallets":
        return [_lerp(_default(name, "slot"), d), _lerp(_default(name, "spacing"), d)]
    param = {"pits": "size", "gaps": "width"}.get(name, "gap")
    src = name if name in ("small_stones", "circles", "pits", "gaps") else "stones"
    return [_lerp(_default(src, param), d)]


def _low(h, name):
    if name == "pallets":
        return h < 0.07
    if name == "pits":
        return h < -0.1
    return h < ndimage.maximum_filter(h, size=51) - 0.5


def _lines(h, name, n):
    if name in ("pallets", "circles", "gaps"):
        return [(0, n // 2)]
    if name == "pits":
        labels, _ = ndimage.label(_low(h, name))
        return [(0, (sy.start + sy.stop - 1) // 2) for _, sy in ndimage.find_objects(labels)]
    return [(1, n // 2)]


def _runs(line):
    d = np.diff(np.concatenate([[0], line.astype(int), [0]]))
    return [(a, b) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)
            if a > 0 and b < line.size]


def measure_tile(name, level, tile, seed=1, deep_notches=False):
    """Openings as built (m) on the lines across the gaps, and the sphere's sink (m below the
    lower top) on the first gap past the platform (no openings: the gaps are notches; with
    ``deep_notches`` they are read 0.9 m deep, to find them)."""
    extra = {"jitter": (0.0, 0.0)} if name == "circles" else {}
    if deep_notches:
        extra["narrow_gap_depth"] = 0.9
    gen = jax.jit(functools.partial(terrain.GENERATORS[name], tile=tile, **extra))
    h = np.asarray(gen(jax.random.key(seed), level / 9))
    s, n = tile.horizontal_scale, tile.cells
    p0 = (n - round(tile.platform_size / s)) // 2
    model = model_of(h, s)
    low = _low(h, name)
    openings, first = [], None
    for axis, index in _lines(h, name, n):
        line_h = h[:, index] if axis == 0 else h[index, :]
        line = low[:, index] if axis == 0 else low[index, :]
        for a, b in _runs(line):
            if p0 <= index < n - p0 and a < n - p0 and b > p0:
                continue  # the platform of pallets (ground level)
            u = np.arange((a - 1) * s, b * s + 1e-9, 2.5e-4)
            pts = [(v, index * s) if axis == 0 else (index * s, v) for v in u]
            openings.append(opening(u, surface(model, pts), line_h[a - 1], line_h[b]))
            if first is None and a >= n - p0:
                mid = (a + b - 1) / 2 * s
                xy = (mid, index * s) if axis == 0 else (index * s, mid)
                lower = min(line_h[a - 1], line_h[b])
                rest, _ = drop(model, xy, max(line_h[a - 1], line_h[b]))
                first = lower - rest
    return h, openings, first


def bench_terrains(tile) -> list[str]:
    rows = []
    for name in PIT_TERRAINS:
        cells = []
        for level in range(10):
            _, ops, sink = measure_tile(name, level, tile)
            nom = "/".join(f"{g * 100:.1f}" for g in nominal_gaps(name, level / 9))
            if not ops:  # notches: drop the sphere on the first one past the platform
                h, _, _ = measure_tile(name, level, tile)
                hd, _, _ = measure_tile(name, level, tile, deep_notches=True)
                n, s = tile.cells, tile.horizontal_scale
                p0 = (n - round(tile.platform_size / s)) // 2
                a, b = next(r for r in _runs(hd[n // 2, :] < -0.5) if r[0] >= n - p0)
                line = h[n // 2, :]
                rest, _ = drop(model_of(h, s), (n // 2 * s, (a + b - 1) / 2 * s),
                               max(line[a - 1], line[b]))
                sink = min(line[a - 1], line[b]) - rest
                cells.append(f"{nom}: notch ({sink * 100:.1f})")
                continue
            lo, hi = min(ops) * 100, max(ops) * 100
            built = f"{lo:.1f}" if hi - lo < 0.05 else f"{lo:.1f}-{hi:.1f}"
            cells.append(f"{nom} -> {built} ({sink * 100:.0f})")
        rows.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return rows


def _slot_near(level, tile):
    """The stones tile and the first bounded run of gap nodes past the platform on its centre
    line along y (read with every notch 0.9 m deep)."""
    n = tile.cells
    p0 = (n - round(tile.platform_size / tile.horizontal_scale)) // 2
    key, d = jax.random.key(1), level / 9
    h = np.asarray(terrain.stones(key, d, tile))
    line = np.asarray(terrain.stones(key, d, tile, narrow_gap_depth=0.9))[n // 2, :] < -0.5
    return h, next((a, b) for a, b in _runs(line) if a >= n - p0)


def figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    panels = []
    # (a) as committed before issue 44: 5 cm cells, a gap of round(g / s) pit nodes.
    s = 0.05
    h = slot_profile(s, 1)
    panels.append(("before: 5 cm cells, stones level 1\n(4.4 cm gap as 1 pit node)", h, s,
                   (12, 13), 0.044, 2))
    tile = terrain.TileSpec(4.0, terrain.TRAINING.horizontal_scale, platform_size=1.0)
    s, n = tile.horizontal_scale, tile.cells
    for level, label in ((1, "stones level 1"), (3, "stones level 3"), (0, "stones level 0")):
        hh, (a, b) = _slot_near(level, tile)
        g = nominal_gaps("stones", level / 9)[0]
        kind = "notch" if g < 0.04 else "pit"
        panels.append((f"{s * 100:g} cm cells, {label}\n({g * 100:.1f} cm gap: {b - a} "
                       f"{kind} node{'s' if b - a > 1 else ''})", hh[n // 2 - 2: n // 2 + 3, :].T,
                       s, (a, b), g, 2))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.6), sharey=True)
    for ax, (title, h, s, (a, b), g, row) in zip(axes, panels, strict=True):
        model = model_of(h, s)
        mid = (a + b - 1) / 2 * s
        u = np.arange(mid - 0.12, mid + 0.12, 2.5e-4)
        z = surface(model, [(v, row * s) for v in u])
        top = float(max(h[a - 1, row], h[b, row]))
        rest, _ = drop(model, (mid, row * s), top)
        ax.fill_between((u - mid) * 100, z * 100 - top * 100, -40, color="0.7", lw=0)
        ax.plot((u - mid) * 100, (z - top) * 100, color="0.2", lw=1.0)
        nodes = np.arange(h.shape[0]) * s
        keep = np.abs(nodes - mid) < 0.12
        ax.plot((nodes[keep] - mid) * 100, (h[keep, row] - top) * 100, "o", ms=3, color="C0",
                label="heightfield nodes")
        ax.axvspan(-g * 50, g * 50, ymin=0.9, ymax=0.93, color="C2", alpha=0.8,
                   label="nominal gap")
        zc = (rest - top + RADIUS) * 100
        if zc > -28:
            ax.add_patch(Circle((0, zc), RADIUS * 100, color="C3", alpha=0.8))
        else:
            text = ("foot falls to\nthe floor, 1 m" if top - rest > 0.9 else
                    f"foot wedged\n{(top - rest) * 100:.0f} cm down")
            ax.annotate(text, (0, -29), (0, -19), ha="center", fontsize=8,
                        arrowprops=dict(arrowstyle="->", color="C3"))
        ax.set_title(title, fontsize=9)
        ax.set_xlim(-12, 12)
        ax.set_ylim(-30, 4)
        ax.set_aspect("equal")
        ax.set_xlabel("across the slot, cm")
    axes[0].set_ylabel("below the walkable top, cm")
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.suptitle("A slot as MuJoCo builds it (mj_ray), and a 2 cm foot sphere (3.1 kg) dropped "
                 "on it (red)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scales", type=float, nargs="+", default=[0.05, 0.02, 0.01])
    p.add_argument("--mjx", action="store_true", help="also drop the sphere in MJX (CPU)")
    p.add_argument("--no-figure", action="store_true")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    if not args.no_figure:
        figure(FIGURE)
    tile = terrain.TileSpec(4.0, terrain.TRAINING.horizontal_scale, platform_size=1.0)
    given = sys.argv[1:] if argv is None else list(argv)
    cmd = " ".join(["JAX_PLATFORMS=cpu python bench/pits.py", *given])
    lines = [
        "# Pits as built",
        "",
        f"- Command: `{cmd}`",
        f"- Date: {datetime.date.today().isoformat()}; mujoco {mujoco.__version__}, "
        f"jax {jax.__version__}",
        "",
        "## Slots: n pit nodes 1 m deep between flat ground",
        "",
        "Opening at the top = (n + 1) cells; measured with `mj_ray` 1 cm below the top. A 2 cm "
        "sphere of 3.1 kg dropped on the middle, 1.5 s: its bottom's depth below the top (MuJoCo "
        "C; MJX impl=\"jax\" on the CPU for n <= 4 with `--mjx`); 'comes out': pulled up with "
        "twice its weight for 0.5 s, it rises above the top. Depths of 100 cm or more: on or "
        "into the floor (the 1 m fall drives the sphere into the floor's prisms).",
        "",
        "| cell (cm) | n | (n + 1) cells (cm) | opening @ 1 cm (cm) | sphere rests (C) "
        "| sphere rests (MJX) | comes out |",
        "|---|---|---|---|---|---|---|",
        *bench_slots(args.scales, args.mjx),
        "",
        f"## Terrains at {tile.horizontal_scale * 100:g} cm cells (4 m tiles, 1 m platform, "
        "seed 1)",
        "",
        "Per level 0..9: nominal gap (cm; pallets: slot/spacing) -> opening as built on the "
        "lines that cross the gaps (cm, min-max, `mj_ray` 1 cm below each side's top), and in "
        "brackets the sphere's rest depth (cm below the lower top) on the first gap past the "
        "platform; 'notch': gaps narrower than the foot, built 1 cm deep. Circles without jitter. "
        "Rest depths of about 100 cm or more are the pit's floor (1 m below the platform; a "
        "foot falling 1 m sinks a few cm into the floor's prisms, in C more than in MJX).",
        "",
        "| terrain | " + " | ".join(f"L{v}" for v in range(10)) + " |",
        "|---|" + "---|" * 10,
        *bench_terrains(tile),
    ]
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
