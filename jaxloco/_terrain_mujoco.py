"""The MuJoCo export of ``jaxloco.terrain``: a ``TerrainGrid`` as a heightfield (``HField``) and
the ways to put one in a model (``MjSpec``, MJCF text, a compiled ``MjModel``).

Host-side numpy; ``mujoco`` is imported only inside the functions that need it, so importing
``jaxloco.terrain`` loads no MuJoCo. Import the names from ``jaxloco.terrain``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxloco import _validate
from jaxloco._terrain_grid import TerrainGrid


class HField(NamedTuple):
    """A MuJoCo heightfield (host numpy arrays).

    MuJoCo's convention: ``data[r, c]`` (row-major, ``nrow x ncol``) is the elevation at
    ``x = pos_x - size[0] + c * 2 size[0] / (ncol - 1)``, ``y = pos_y - size[1] + r * 2 size[1] /
    (nrow - 1)``: rows run along y, columns along x. Elevation ``= pos_z + data * size[2]``;
    ``size[3]`` is the base's depth below ``pos_z``. So ``data = (heights.T - min) / range``.

    Attributes:
      nrow: nodes along y (``Ny``).
      ncol: nodes along x (``Nx``).
      size: ``(4,)`` ``(half x extent, half y extent, elevation range, base depth)``, m.
      pos: ``(3,)`` the geom's position: the grid's centre and its lowest height, m.
      data: ``(nrow, ncol)`` float32 in ``[0, 1]`` (min 0, max 1 unless flat: MuJoCo
        renormalises user data to that range).
    """

    nrow: int
    ncol: int
    size: np.ndarray
    pos: np.ndarray
    data: np.ndarray


def _half_extent(n: int, s: float) -> float:
    """``(n - 1) s / 2``, m, rounded up by ulps until MuJoCo's node spacing ``2 half / (n - 1)``
    is not below ``s`` in float64: MJX sizes the patch of cells it collides a geom with as
    ``ceil(2 r / spacing) + 1`` per axis, so a spacing one ulp short of 2 cm would give a 2 cm
    foot 4 x 4 cells instead of 3 x 3 (1.8 x the prisms); the surface moves by < 1e-15 m."""
    half = (n - 1) * s / 2
    while 2 * half / (n - 1) < s:
        half = float(np.nextafter(half, np.inf))
    return half


def to_hfield(grid: TerrainGrid, *, base_depth: float = 1.0) -> HField:
    """The grid as a MuJoCo heightfield (host function).

    Args:
      grid: the terrain grid.
      base_depth: ``size[3]``, m (``TerrainConfig.base_depth``).

    Returns:
      An ``HField``; a flat grid gets ``size[2] = 1`` and zero data.
    """
    _validate.positive("to_hfield", "base_depth", base_depth)
    h = np.asarray(grid.heights, np.float64)
    nx, ny = h.shape
    lo, hi = float(h.min()), float(h.max())
    span = hi - lo if hi > lo else 1.0
    s = grid.horizontal_scale
    half = np.array([_half_extent(nx, s), _half_extent(ny, s)])
    origin = np.asarray(grid.origin_xy, np.float64)
    return HField(
        nrow=ny,
        ncol=nx,
        size=np.array([half[0], half[1], span, base_depth]),
        pos=np.array([origin[0] + half[0], origin[1] + half[1], lo]),
        data=np.ascontiguousarray(((h - lo) / span).T, dtype=np.float32),
    )


def add_hfield_to_spec(spec, hfield: HField, *, name: str = "terrain", **geom_attrs):
    """Add the heightfield asset and a world geom of it to a ``mujoco.MjSpec``.

    Args:
      spec: ``mujoco.MjSpec`` to modify in place.
      hfield: from ``to_hfield``.
      name: name of both the hfield asset and the geom.
      **geom_attrs: further ``MjsGeom`` attributes (``friction=...``, ``conaffinity=...``).

    Returns:
      The new ``mujoco.MjsGeom``.

    Example:
      >>> import jax, mujoco
      >>> from jaxloco.terrain import TEST, build_grid
      >>> spec = mujoco.MjSpec()
      >>> hfield = to_hfield(build_grid(jax.random.key(0), TEST))
      >>> geom = add_hfield_to_spec(spec, hfield)
      >>> model = spec.compile()
      >>> model.nhfield, (int(model.hfield_nrow[0]), int(model.hfield_ncol[0])) == hfield.data.shape
      (1, True)
    """
    import mujoco

    spec.add_hfield(
        name=name,
        nrow=hfield.nrow,
        ncol=hfield.ncol,
        size=[float(v) for v in hfield.size],
        userdata=hfield.data.reshape(-1),
    )
    geom = spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname=name,
        pos=[float(v) for v in hfield.pos],
    )
    for attr, value in geom_attrs.items():
        setattr(geom, attr, value)
    return geom


def hfield_mjcf(hfield: HField, *, name: str = "terrain") -> tuple[str, str]:
    """MJCF snippets for an XML model: the ``<hfield>`` asset (without elevation data, which would
    be megabytes of text) and the world ``<geom>``. Fill the data after compiling with
    ``write_hfield_data``.

    Args:
      hfield: from ``to_hfield``.
      name: name of both the hfield asset and the geom.

    Returns:
      ``(asset_xml, geom_xml)``.
    """
    size = " ".join(f"{v:.17g}" for v in hfield.size)  # all digits: _half_extent's ulps
    pos = " ".join(f"{v:.9g}" for v in hfield.pos)
    asset = f'<hfield name="{name}" nrow="{hfield.nrow}" ncol="{hfield.ncol}" size="{size}"/>'
    geom = f'<geom name="{name}" type="hfield" hfield="{name}" pos="{pos}"/>'
    return asset, geom


def write_hfield_data(model, hfield: HField, *, name: str = "terrain") -> None:
    """Copy ``hfield.data`` into a compiled ``mujoco.MjModel``'s heightfield ``name`` (do it
    before ``mjx.put_model``).

    Args:
      model: compiled ``mujoco.MjModel``, modified in place.
      hfield: from ``to_hfield`` (its ``data`` must be ``(nrow, ncol)`` like the model's).
      name: name of the model's heightfield.

    Raises:
      ValueError: the model's heightfield has another shape.
    """
    import mujoco

    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, name)
    if hid < 0:
        raise ValueError(f"write_hfield_data: the model has no hfield named {name!r}")
    shape = (int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid]))
    if shape != hfield.data.shape:
        raise ValueError(
            f"write_hfield_data: hfield {name!r} is {shape}; the data is {hfield.data.shape}"
        )
    adr = int(model.hfield_adr[hid])
    model.hfield_data[adr : adr + hfield.data.size] = hfield.data.reshape(-1)
