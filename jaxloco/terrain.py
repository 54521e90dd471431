"""Terrain: sub-terrain generators, the curriculum grid, height sampling and MuJoCo heightfields.

Everything here is world-frame (``W_``) geometry in metres, except ``height_scan``'s output, which
is in the yaw-aligned base frame ``Y_`` (see ``jaxloco.frames``). The level update rule lives in
``jaxloco.curriculum`` (``update_levels`` is re-exported here).

Layout
------
This module is the public face; import every name from it. The code lives in four private
stages, each importing only the stages before it: ``_terrain_generators`` (``TileSpec`` and the
sixteen generators: one tile from a key and a difficulty; a package whose ``_signature`` room
writes the generators' shared signature and its arguments' documentation once for all of them),
``_terrain_grid`` (``TerrainConfig``, its presets and the grid assembled from tiles),
``_terrain_sampling`` (heights under points and the height scan: reads a grid, never builds one)
and ``_terrain_mujoco`` (the heightfield export; MuJoCo is imported only inside its functions).
Private stages rather than a ``terrain/`` package, so that ``jaxloco/terrain.py`` stays the file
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
cells (half up) the way legged_gym counts pixels, and built so that MuJoCo's surface has them: a gap
has one node fewer than its cells, the feature beside it one more ("Pits as built" below).

Training terrains (the paper's six; legged_gym's parameters; ``d`` = difficulty):

==============  =========================================  ========================================
name            geometry                                   grows with difficulty
==============  =========================================  ========================================
``smooth``      pyramid slope, hill or valley (the key's   slope 0 -> 0.4 (rise / run)
                coin), flat top/bottom = the platform
``rough``       ``smooth``'s slope plus uniform noise on   slope 0 -> 0.4; noise half-range
                a 0.2 m lattice, 5 mm steps, bilinear      0.025 -> 0.075 m (legged_gym: 0.05 at
                                                           every level)
``stairs_up``   pyramid of 0.31 m steps (0.32 m at 2 cm    step height 0.05 + 0.18 d m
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
                        one pit node at least between discs   0 -> 0.05, top +-(0.01 -> 0.08) m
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

Pits as built
-------------
MuJoCo and MJX collide a heightfield as two triangular prisms per cell, so the surface between a
walkable node and a pit node is a slope one cell wide: a run of ``k`` pit nodes opens ``k + 1``
cells at the top and ``k - 1`` at the bottom, and a single pit node is a V. Every generator
therefore gives a gap ``round(gap / s) - 1`` nodes (half up) and the feature beside it (stone,
beam, board, disc, land) one node more than its own cells, the pitch unchanged: the opening at the
top and the feature's flat top are both the nominal within half a cell (the holes of ``pits`` and
the trenches of ``gaps`` alike). A gap narrower than ``narrow_gap`` (0.04 m, the A1's foot
diameter; of the table's levels only level 0's 2.5 cm), or one that rounds to fewer than two
cells (it would open twice as wide), is a notch instead: at least one node, ``narrow_gap_depth``
(1 cm) below the lowest top within reach, on every terrain that has gaps. A gap that the platform
or the tile's edge would cut (narrower than its kind, down to a one-node V at the seam of two
tiles each made alone) is filled: to the platform's level, the ring's (``stones_stairs_*``) or the
pallet's top. ``docs/terrains/slot_cross_section.png`` (``bench/pits.py``) is a slot as built, a
2 cm foot sphere dropped on it:

.. image:: ../docs/terrains/slot_cross_section.png

The resolution, ``horizontal_scale = 0.02`` by default, is chosen by measurement
(``bench/pits.py`` -> ``bench/results/pits.md``, ``bench/bench_terrain.py`` ->
``bench/results/terrain.md``; MuJoCo 4.0 C and MJX ``impl="jax"`` on the CPU):

* The law. One pit node opens two cells, so an opening matches a gap within half a cell only if
  the gap is at least 1.5 cells: the paper's level 1 (4.4 cm) needs ``s <= 2.9`` cm. At 5 cm cells
  levels 1 and 2 (4.4, 6.4 cm) could only be notches or 10 cm V's, and a 2 cm foot of 3.1 kg
  (a quarter of the A1) dropped on a 10 cm V wedges 0.65 m down and stays there pulled up with
  twice its weight (the funnel that kept the stones terrain from training past level 1).
* The cost. MJX collides a 2 cm foot with ``ceil(2 r / s) + 1`` cells per axis: 2 x 2 at 5 and
  4 cm, 3 x 3 from 2.5 to 2 cm, 5 x 5 at 1.25 and 1 cm. The robot's MJX physics step (64 robots,
  feet colliding; two runs on the shared 2-core machine) took 46-57 us per robot at 5 cm,
  55-74 us at 2 cm (1.18-1.29 x; the collision alone 1.5-2.0 x) and 87-135 us at 1 cm
  (1.9-2.35 x; collision 3.3-5.1 x). ``to_hfield`` rounds the half extents up
  by ulps, else a spacing one ulp short of 2 cm gave the training grid a 4 x 3 patch. Memory: the
  training grid with its border (130 m x 98 m) is 5.1 M nodes at 5 cm, 31.9 M at 2 cm, 127 M at
  1 cm, float32, held twice on the device (the grid, MJX's hfield): 41 MB, 255 MB, 1 GB. On a GPU:
  ``python bench/bench_env.py --num-envs 4096 --horizontal-scale 0.05 0.02 0.01``.
* The choice: 2 cm, the finest cell with MJX's 3 x 3 patch. The paper's stones then open 4, 6, 8,
  10, 12, 14, 16, 18, 20 cm at levels 1-9 (nominal 4.4, 6.4, 8.3, ..., 20) and level 0 is a notch
  a dropped foot rests on 0.5 cm down (and leaves when pulled); each OOD gap opens its nominal
  within 1 cm (level 0's 5 cm gaps of ``small_stones``, ``pallets``, ``circles``, ``gaps``: 6 cm,
  the half-up tie). Box geoms (vertical walls) would add a collision pair per box and foot,
  thousands on the training grid (MJX's ``max_geom_pairs`` culls them only with a top-k over all
  pairs each step); a second, finer heightfield over the pit terrains alone would save memory but
  not time (MJX collides every foot with every heightfield, 4 + 9 cells at 5 + 2 cm).

What no heightfield removes: walls still slope over one cell, so a hole a little wider than the
foot narrows below the foot's width part-way down and catches it there. Measured at 2 cm (MuJoCo
C, ``bench/results/pits.md``): a 4 cm opening (stones level 1, one pit node) holds the dropped
foot 3-4 cm down, a 6 cm opening (level 2) 0.55 m down, from 8 cm (level 3) it falls to the floor;
a foot caught so does not come out pulled up with twice its weight. With vertical walls (the
paper's Isaac Gym trimesh) the same foot would fall to the floor: a foot inside such a gap is lost
either way. What the build fixes is the width in which a foot is caught, no longer one cell wider
than the gap; 1 cm cells would narrow the band of such openings to 4 and 5 cm (a 6 cm one lets
the foot fall to the floor) at about twice the physics.

The cell also changes a foot's contact on flat ground: the foot touches more prisms, 2-3 active
contacts per foot in MJX at 2 cm (1-2 at 5 cm, 4 at 1 cm; in MuJoCo C up to 7). A policy
trained at 5 cm walks differently at 2 cm (``policies/flat-mlp`` on flat ground, 5 s at 1 m/s:
3.48 m at 5 cm, 2.93 m at 2 cm, 1.74 m at 1 cm in MuJoCo C; MJX tracking error 0.27 -> 0.37 m/s):
a policy is evaluated at the cell it was trained on, or retrained. ``FLAT`` (no pits) keeps 5 cm
cells, and so does the player's flat world (``jaxloco.export.build_world_model``).

Sampling. ``sample_heights`` and ``height_scan`` read the same array at any resolution: exactly
MuJoCo's surface with ``method="triangle"``, within a quarter of the cell's twist bilinearly.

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
same tiles as the training grid built from the same key. ``build_eval_grid`` builds such a grid:
one column per (terrain, level), that tile repeated along +x (the evaluation protocol's grid, and
the player's worlds).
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
    build_eval_grid,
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
    "build_eval_grid",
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
