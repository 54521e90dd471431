"""Terrain: sub-terrain generators, the curriculum grid, height sampling and MuJoCo heightfields.

Everything here is world-frame (``W_``) geometry in metres, except ``height_scan``'s output, which
is in the yaw-aligned base frame ``Y_`` (see ``jaxloco.frames``). The level update rule lives in
``jaxloco.curriculum`` (``update_levels`` is re-exported here).

Layout
------
This module is the public face; import every name from it. The code lives in four private
modules, one per stage, each importing only the stages before it:
``_terrain_generators`` (``TileSpec`` and the sixteen generators: one tile from a key and a
difficulty), ``_terrain_grid`` (``TerrainConfig``, its presets and the grid assembled from tiles),
``_terrain_sampling`` (heights under points and the height scan: reads a grid, never builds one)
and ``_terrain_mujoco`` (the heightfield export; MuJoCo is imported only inside its functions).
Private modules rather than a ``terrain/`` package, so that ``jaxloco/terrain.py`` stays the file
the design notes name, and the split adds no second public path to any name (optax keeps its
code in ``_src`` behind its public modules the same way).

Sub-terrain generators
----------------------
A generator is a pure function ``gen(key, difficulty, tile=TileSpec(), **params) -> (n, n)``
float32 heights, m. ``tile`` (a ``TileSpec``, the same for every generator) holds ``tile_size``,
``horizontal_scale``, ``platform_size`` and ``pit_depth``; ``n = tile_size / horizontal_scale``.
(The older form, those four as keywords, still works and warns.) ``difficulty`` is a scalar in
``[0, 1]`` (clipped), level ``L`` of ``0..9`` being ``L / 9``; it may be traced (one compilation
serves every level). Node ``(a, b)`` of a tile
sits at the centre of its ``horizontal_scale``-wide pixel, local coordinates
``((a - (n - 1) / 2) * s, (b - (n - 1) / 2) * s)`` from the tile centre, ``a`` along +x. Every
generator keeps a flat square platform of ``platform_size`` (legged_gym: 3 m) at the tile centre,
the spawn point. A parameter written ``(v0, v1)`` is the value at difficulty 0 and at difficulty 1,
linear in between. Lengths that define a feature (stone, gap, step, beam, slot) are rounded to whole
cells (half up) the way legged_gym counts pixels; a gap or slot is at least one cell.

Training terrains (the paper's six; legged_gym's parameters; ``d`` = difficulty):

==============  =========================================  ========================================
name            geometry                                   grows with difficulty
==============  =========================================  ========================================
``smooth``      pyramid slope, hill or valley (the key's   slope 0 -> 0.4 (rise / run)
                coin), flat top/bottom = the platform
``rough``       ``smooth``'s slope plus uniform noise on   slope 0 -> 0.4; noise half-range
                a 0.2 m lattice, 5 mm steps, bilinear      0.025 -> 0.075 m (legged_gym: 0.05 at
                                                           every level)
``stairs_up``   pyramid of 0.31 m steps (0.30 m at 5 cm    step height 0.05 + 0.18 d m
                cells), platform lowest: walking out climbs
``stairs_down`` the same, platform highest                 step height 0.05 + 0.18 d m
``discrete``    20 rectangles of 1-2 m, heights from       h = 0.05 + 0.2 d m
                {-h, -h/2, h/2, h}
``stones``      square stones on a lattice over a pit of   the paper's table: size 0.92 -> 0.40,
                ``pit_depth`` (reading below)              gap 0.025 -> 0.20, shift 0 -> 0.10,
                                                           height 0.01 -> 0.10 m
==============  =========================================  ========================================

Out-of-domain evaluation terrains (the paper names them but gives no parameters; ours):

======================  ====================================  ====================================
name                    geometry                              grows with difficulty
======================  ====================================  ====================================
``beams``               parallel beams along x, 1.0 m apart,  width 0.50 -> 0.20 m; each beam's
                        one on the tile's centre line, over   top uniform in +-(0 -> 0.05) m
                        a pit of ``pit_depth``
``pallets``             0.8 m (x) x 1.2 m (y) pallets, top    board 0.15 -> 0.10, slot
                        boards along y; slots and the space   0.05 -> 0.15, spacing 0.05 -> 0.20 m;
                        between pallets drop to the ground    top 0.144 m + U(0, 0 -> 0.144) m
                        (the platform's level)                per pallet
``circles``             disc stones on a square lattice over  diameter 0.60 -> 0.30, edge gap
                        a pit of ``pit_depth``, whole cells,  0.05 -> 0.20, centre jitter
                        gaps at least one cell                0 -> 0.05, top +-(0.01 -> 0.08) m
``small_stones``        the stones lattice, smaller, denser   size 0.30 -> 0.15, gap 0.05 -> 0.15,
                                                              shift 0 -> 0.05, height 0.01 -> 0.05
``pits``                one square hole per 1 m lattice       hole 0.10 -> 0.50 m, depth
                        cell, jittered, holes kept apart      0.2 -> 1.0 m
``gaps``                concentric square trenches from the   width 0.05 -> 0.30 m, 1.0 m of
                        platform edge out, ``pit_depth`` deep ground between trenches
``stones_rough`` S+R    ``stones`` with ``rough``'s noise on  the table; noise 0.025 -> 0.075 m
                        the stone tops
``stones_stairs_up``    ``stones``, each ring of stones       the table; step 0.05 + 0.18 d m
S+SU                    around the platform one step higher
``stones_stairs_down``  one step lower per ring               the table; step 0.05 + 0.18 d m
S+SD
``flat``                zero everywhere                       nothing
======================  ====================================  ====================================

Reading of the stones table (the paper's Table "Parameters of the stone terrain"): *size* is the
side of a square stone; *gap* the free space between neighbouring stones, along x between rows and
along y within a row; *max. shift* the largest offset of a row of stones along y from the aligned
lattice (each row draws an offset uniformly in whole cells from ``[-shift, shift]``), which
staggers the rows and keeps every gap exact (legged_gym's stepping stones likewise offset each row
by a random amount); *max. height* the largest deviation of a stone's top from the platform's
level: each stone's top is uniform in ``[-height, height]``. Between stones lies a pit
``pit_depth`` (1 m) below the platform. The lattice puts one stone on the tile centre; the
platform is overlaid on the stones it covers.

Resolution. The default ``horizontal_scale`` is 0.05 m. MJX collides a geom with the
``(ceil(2 r / s) + 1)^2`` cells under its bounding radius ``r``: for a 2 cm foot sphere that is
2 x 2 cells at 0.1 m and at 0.05 m but 3 x 3 at 0.025 m (2.25 x the prisms); for a 0.12 m calf
capsule 36 cells at 0.05 m, 121 at 0.025 m; the grid itself is 4 x larger at 0.025 m.
Measured on CPU (``bench/results/terrain.md``): MJX's collision of four 2 cm feet with the
heightfield takes the same time at 0.1 and 0.05 m and 2.1 x at 0.025 m, a few per cent of a whole
MJX step either way. At 0.05 m the table rounds to whole cells: level 0 is stones of 18 cells
(0.90 m) with a 1-cell gap (0.05 m: 2.5 cm rounds up to one cell below the stone tops, so a gap
is always present), level 9 is exactly 8 / 4 / 2 cells (0.40 / 0.20 / 0.10 m).
``horizontal_scale = 0.025`` represents level 0 (37 / 1 cells) almost exactly. MuJoCo
triangulates each cell, so a wall between a stone node and a pit node is a slope one cell wide: the
hole is ``(gap + s)`` wide at the stone tops, ``gap`` wide half-way down and ``(gap - s)`` at the
bottom (Isaac Gym's trimesh made such walls vertical).

Narrow gaps. A gap narrower than a foot (``narrow_gap`` = 0.04 m, the A1's foot diameter; of the
table's levels only level 0's 2.5 cm, level 1's is 4.4 cm) is not a pit for the foot: in the paper
(vertical walls, exact widths) a 2 cm foot cannot enter a 2.5 cm gap, and level 0 is nearly flat. A
one-cell gap 1 m deep becomes, once triangulated, a V-groove 10 cm wide at the top into which a
foot sphere wedges deeply. So the nodes of a gap narrower than ``narrow_gap`` lie only
``narrow_gap_depth`` (1 cm) below the lowest stone top around them (the 3 x 3 neighbourhood); wider
gaps keep the pit. The same holds on the out-of-domain terrains built on the paper's stones
(``stones_rough``, ``stones_stairs_up``, ``stones_stairs_down``), whose level 0 has the table's 2.5
cm gaps too: there the lowest top is that of the noisy stone, or of the lower ring where a gap
separates two rings.

The grid
--------
``build_grid`` tiles ``levels x types`` sub-terrains, legged_gym style: axis 0 (x) runs over the
levels, axis 1 (y) over the types, ``tile_size`` each, inside a flat border of ``border_size`` at
height 0 (the height every tile edge of the training terrains has). Tile ``(l, t)`` has its centre
at world ``((l + 0.5) * tile_size, (t + 0.5) * tile_size)``. Index convention: ``heights[i, j]`` is
the world height at ``x = origin_xy[0] + i * s``, ``y = origin_xy[1] + j * s``; with the half-cell
node placement, ``origin_xy = -border_size + s / 2``. legged_gym spreads the types over 20
columns in proportion; here each type has one column (robots never touch each other, in MJX as
in legged_gym's per-robot collision groups, so many may share a tile), ``proportions`` are the
probabilities with which a robot's column is drawn at its first reset, and a name repeated in
``types`` adds another random instance. A tile depends only on ``(key, type name, level)`` (and
the copy number of a repeated name), so an evaluation grid of chosen types and levels has the
same tiles as the training grid built from the same key.
"""

from __future__ import annotations

from jaxloco._terrain_generators import (
    GENERATORS,
    OOD_TYPES,
    TRAINING_TYPES,
    Generator,
    Ramp,
    TileSpec,
    beams,
    circles,
    discrete,
    flat,
    gaps,
    pallets,
    pits,
    rough,
    small_stones,
    smooth,
    stairs_down,
    stairs_up,
    stones,
    stones_rough,
    stones_stairs_down,
    stones_stairs_up,
    tile_cells,
)
from jaxloco._terrain_grid import (
    EVALUATION,
    FLAT,
    TEST,
    TRAINING,
    TerrainConfig,
    TerrainGrid,
    build_grid,
    grid_from_heights,
    spawn_origins,
    tile_heights,
    tile_key,
)
from jaxloco._terrain_mujoco import (
    HField,
    add_hfield_to_spec,
    hfield_mjcf,
    to_hfield,
    write_hfield_data,
)
from jaxloco._terrain_sampling import height_scan, sample_heights
from jaxloco.curriculum import update_levels

__all__ = [
    "Ramp",
    "TileSpec",
    "flat",
    "smooth",
    "rough",
    "stairs_up",
    "stairs_down",
    "discrete",
    "stones",
    "beams",
    "pallets",
    "circles",
    "small_stones",
    "pits",
    "gaps",
    "stones_rough",
    "stones_stairs_up",
    "stones_stairs_down",
    "Generator",
    "GENERATORS",
    "TRAINING_TYPES",
    "OOD_TYPES",
    "TerrainConfig",
    "TRAINING",
    "EVALUATION",
    "FLAT",
    "TEST",
    "TerrainGrid",
    "build_grid",
    "grid_from_heights",
    "tile_key",
    "tile_cells",
    "tile_heights",
    "spawn_origins",
    "sample_heights",
    "height_scan",
    "HField",
    "to_hfield",
    "add_hfield_to_spec",
    "hfield_mjcf",
    "write_hfield_data",
    "update_levels",
]
