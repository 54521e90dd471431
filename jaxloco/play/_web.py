"""A policy in C MuJoCo, watched and steered from a web browser (viser): for a headless machine,
where MuJoCo's own viewer cannot open a window.

Two parts, so that each can be used and tested alone:

* :class:`Player`: one robot of one policy on one terrain tile and level, its command, pause and
  single steps, resets and world rebuilds (numpy and mujoco; no web server). :func:`scene_frame`
  reads what a picture of it shows (:class:`SceneFrame`).
* :class:`WebViewer`: a ``viser`` server that draws a :class:`Player` (the terrain around the
  robot as a mesh, the robot's geoms, the height-scan points, the foot position map, arrows of the
  commanded and the actual base velocity) and steps it in real time in a thread, with GUI controls:
  pause / resume, one step, the command (vx, vy, yaw rate or heading), the terrain and level
  (rebuilds the world), reset.

``viser`` is the ``viewer`` extra (``pip install -e ".[viewer]"``); it is imported when a
:class:`WebViewer` is made, so the rest of ``jaxloco.play`` does not need it.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import threading
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from jaxloco.play._observe import quat_to_matrix, yaw_of
from jaxloco.play._run import Simulation, reset_data
from jaxloco.play._spec import PolicySpec
from jaxloco.play._world import load_world, world_index
from jaxloco.policy import Policy

__all__ = ["Player", "SceneFrame", "scene_frame", "terrain_mesh", "terrain_patches", "WebViewer",
           "run_web"]

# The web viewer's world is shorter than the headless runs' (a rebuild is paid while a user waits):
# 32 m of the tile along +x, then the flat border.
WEB_WORLD_LENGTH_M = 32.0


class Player:
    """One robot of a policy stepped in C MuJoCo under a command the user changes.

    The command is the joystick's: in the robot's frame (``vx``, ``vy`` m/s, and the yaw rate
    rad/s; for a policy trained with heading commands the third entry is the target heading, rad,
    world frame). Each step it is turned into the stored command the policy observes (world frame
    for a global-mode policy, as ``run_viewer`` does). A robot that falls is put back at the spawn
    point. Every method takes :attr:`lock`, so a GUI thread and a stepping thread may share it.

    Args:
      policy, meta: from :func:`jaxloco.play.load_policy`.
      terrain, level: the world's tile (``jaxloco.terrain.GENERATORS``, 0..9).
      command: ``(3,)`` the starting command, robot frame (see above).
      length_m: m of terrain along +x (:func:`jaxloco.play.load_world`).
      world: ``(model, W_spawn)`` to use instead of building one (then ``terrain`` and ``level``
        only label it).
    """

    def __init__(self, policy: Policy, meta: dict, terrain: str = "flat", level: int = 0,
                 command: Sequence[float] = (0.0, 0.0, 0.0), *,
                 length_m: float = WEB_WORLD_LENGTH_M,
                 world: tuple[mujoco.MjModel, np.ndarray] | None = None):
        self.policy, self.meta = policy, meta
        self.spec = PolicySpec.from_metadata(meta)
        self.length_m = float(length_m)
        self.lock = threading.RLock()
        self.command = np.zeros(3)
        self.set_command(*command)
        self.falls = 0
        self.last_fall: str | None = None
        self.world_version = 0
        self.load(terrain, level, world=world)

    @property
    def heading_commands(self) -> bool:
        """Whether the policy's third command entry is a target heading (else a yaw rate)."""
        return self.spec.heading is not None

    def command_ranges(self) -> tuple[tuple[float, float], ...]:
        """``((lo, hi),) * 3`` of the command entries: the policy's training ranges of ``vx``,
        ``vy`` (m/s) and yaw rate (rad/s), or ``(-pi, pi)`` for a heading (rad)."""
        c = self.meta["command"]
        third = (-math.pi, math.pi) if self.heading_commands else tuple(c["yaw_rate"])
        return tuple(c["lin_vel_x"]), tuple(c["lin_vel_y"]), third

    def load(self, terrain: str, level: int,
             world: tuple[mujoco.MjModel, np.ndarray] | None = None) -> None:
        """Build the world of ``(terrain, level)`` (JAX for a tile other than an export's flat
        world; seconds) and put the robot at its spawn point. The current world keeps running
        while the new one is built.

        Raises:
          ValueError: an unknown terrain or a level outside 0..9 (the world is unchanged).
        """
        if world is None:
            world = load_world(self.meta, terrain, level, self.policy.directory,
                               length_m=self.length_m)
        model, spawn = world
        index = world_index(model, self.spec)
        d = mujoco.MjData(model)
        reset_data(model, d, index, self.spec, spawn)
        sim = Simulation(self.policy, self.spec, model, d.qpos[None].copy(), np.zeros((1, 3)),
                         stop_on_fall=False)
        with self.lock:
            self.terrain, self.level = terrain, int(level)
            self.model, self.W_spawn, self.index, self.sim = model, np.asarray(spawn), index, sim
            self.falls, self.last_fall = 0, None
            self.world_version += 1

    @property
    def data(self) -> mujoco.MjData:
        """The robot's ``MjData``."""
        return self.sim.datas[0]

    @property
    def steps(self) -> int:
        """Control steps since the world was built (resets do not restart it)."""
        return self.sim.steps

    @property
    def time(self) -> float:
        """s simulated since the world was built."""
        return self.sim.time

    def set_command(self, vx: float | None = None, vy: float | None = None,
                    third: float | None = None) -> None:
        """Change entries of the command (robot frame: m/s, m/s, rad/s or heading rad); ``None``
        keeps one."""
        with self.lock:
            for i, v in enumerate((vx, vy, third)):
                if v is not None:
                    self.command[i] = float(v)

    def stored_command(self) -> np.ndarray:
        """``(3,)`` the command the policy observes now (``Simulation.W_commands``' row): the
        joystick command turned into the world frame by the base's yaw for a global-mode policy."""
        with self.lock:
            cmd = self.command.copy()
            if self.spec.command_mode == "global":
                yaw = float(yaw_of(self.data.qpos[3:7]))
                c, s = math.cos(yaw), math.sin(yaw)
                cmd[:2] = [c * self.command[0] - s * self.command[1],
                           s * self.command[0] + c * self.command[1]]
            return cmd

    def reset(self) -> None:
        """Put the robot back at the spawn point, at rest, facing +x."""
        with self.lock:
            reset_data(self.model, self.data, self.index, self.spec, self.W_spawn)
            self.sim.fell[0], self.sim.last_action[0] = None, 0.0

    def step(self) -> str | None:
        """One control step (``spec.dt`` s) under the current command.

        Returns:
          ``None``, or why the robot fell in this step (``fall_state``'s reason); it is then back
          at the spawn point.
        """
        with self.lock:
            self.sim.W_commands[0] = self.stored_command()
            self.sim.step()
            why = self.sim.fell[0]
            if why is not None:
                self.falls += 1
                self.last_fall = why
                self.reset()
            return why


@dataclasses.dataclass(frozen=True)
class SceneFrame:
    """What one picture of a :class:`Player` shows, world frame, m (float64).

    Attributes:
      geom_ids: ``(G,)`` the robot's geoms (bodies from the trunk down).
      geom_pos: ``(G, 3)`` their centres; ``geom_quat`` ``(G, 4)`` their orientations ``(w, x, y,
        z)``.
      W_base: ``(3,)`` the trunk's position; ``yaw`` rad its heading.
      scan: ``(17, 11, 3)`` the height-scan points the policy observes (on the terrain).
      footmap: ``(17, 11)`` the foot position map, the largest of the four feet's channels, in
        ``[0, footmap_weight]``.
      W_command_vel: ``(3,)`` m/s, the commanded base velocity in the world (z 0; in the robot's
        frame turned by its yaw, whatever the policy's command mode).
      W_vel: ``(3,)`` m/s, the base's actual linear velocity.
      B_vel: ``(3,)`` m/s, the same in the base frame; ``yaw_rate`` rad/s the base's.
      time, steps, falls: s, control steps, falls since the world was built.
    """

    geom_ids: np.ndarray
    geom_pos: np.ndarray
    geom_quat: np.ndarray
    W_base: np.ndarray
    yaw: float
    scan: np.ndarray
    footmap: np.ndarray
    W_command_vel: np.ndarray
    W_vel: np.ndarray
    B_vel: np.ndarray
    yaw_rate: float
    time: float
    steps: int
    falls: int


def robot_geoms(model: mujoco.MjModel, trunk_body: int) -> np.ndarray:
    """``(G,)`` ids of the robot's geoms: those of the trunk body and the bodies after it."""
    return np.nonzero(model.geom_bodyid >= trunk_body)[0]


def scene_frame(player: Player) -> SceneFrame:
    """Read a :class:`SceneFrame` from the player's state now (the scan and the foot map are the
    observation's, computed afresh: 187 rays, about a millisecond).

    Args:
      player: the :class:`Player`.

    Returns:
      The :class:`SceneFrame`.
    """
    with player.lock:
        model, d = player.model, player.data
        ids = robot_geoms(model, player.index.trunk_body)
        quats = np.zeros((len(ids), 4))
        for k, g in enumerate(ids):
            mujoco.mju_mat2Quat(quats[k], d.geom_xmat[g])
        _, scan, fmap = player.sim.observations()
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        command = player.command.copy()
        out = dict(time=player.time, steps=player.steps, falls=player.falls,
                   geom_pos=d.geom_xpos[ids].copy())
    yaw = float(yaw_of(qpos[3:7]))
    c, s = math.cos(yaw), math.sin(yaw)
    Y = scan[0].astype(np.float64)  # yaw frame, z relative to the base
    W_scan = np.stack([qpos[0] + c * Y[..., 0] - s * Y[..., 1],
                       qpos[1] + s * Y[..., 0] + c * Y[..., 1], qpos[2] + Y[..., 2]], -1)
    R = quat_to_matrix(qpos[3:7])
    return SceneFrame(
        geom_ids=ids, geom_quat=quats, W_base=qpos[0:3], yaw=yaw, scan=W_scan,
        footmap=fmap[0].max(-1).astype(np.float64),
        W_command_vel=np.array([c * command[0] - s * command[1],
                                s * command[0] + c * command[1], 0.0]),
        W_vel=qvel[0:3], B_vel=R.T @ qvel[0:3], yaw_rate=float(qvel[5]), **out)


def terrain_mesh(model: mujoco.MjModel, geom: int, W_center_xy: Sequence[float],
                 radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The terrain geom's surface within a square around a point, as a triangle mesh.

    A heightfield is read at its own resolution (every sample inside the square: stair edges and
    stones keep their shape); a plane is a flat square.

    Args:
      model: the world.
      geom: the terrain geom (``WorldIndex.terrain_geom``): an ``mjGEOM_HFIELD`` or a plane,
        unrotated.
      W_center_xy: ``(2,)`` m, the square's centre.
      radius_m: m, half its side.

    Returns:
      ``vertices (V, 3)`` m world frame, ``faces (F, 3)`` int32 (counter-clockwise seen from above),
      ``heights01 (V,)`` each vertex's height scaled to ``[0, 1]`` over the heightfield's range
      (for colours).

    Raises:
      ValueError: another geom type, or the square misses the heightfield.
    """
    cx, cy = (float(v) for v in W_center_xy)
    pos = model.geom_pos[geom]
    if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_PLANE:
        xs = np.array([cx - radius_m, cx + radius_m])
        ys = np.array([cy - radius_m, cy + radius_m])
        z = np.full((2, 2), float(pos[2]))
        z01 = np.zeros((2, 2))
    elif model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_HFIELD:
        h = model.geom_dataid[geom]
        nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        sx, sy, sz, _ = model.hfield_size[h]
        adr = model.hfield_adr[h]
        data = model.hfield_data[adr:adr + nrow * ncol].reshape(nrow, ncol)  # rows along y
        gx = pos[0] + np.linspace(-sx, sx, ncol)
        gy = pos[1] + np.linspace(-sy, sy, nrow)
        j = np.nonzero(np.abs(gx - cx) <= radius_m)[0]
        i = np.nonzero(np.abs(gy - cy) <= radius_m)[0]
        if len(i) < 2 or len(j) < 2:
            raise ValueError(f"terrain_mesh: the square around {(cx, cy)} misses the heightfield")
        xs, ys = gx[j], gy[i]
        z01 = data[i[0]:i[-1] + 1, j[0]:j[-1] + 1].astype(np.float64)
        z = pos[2] + sz * z01
    else:
        raise ValueError(f"terrain_mesh: the geom's type is {model.geom_type[geom]}; expected a "
                         "heightfield or a plane")
    ny, nx = z.shape
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    vertices = np.stack([X, Y, z], -1).reshape(-1, 3)
    v = np.arange(ny * nx).reshape(ny, nx)
    a, b, c, d = v[:-1, :-1], v[:-1, 1:], v[1:, 1:], v[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)]).astype(np.int32)
    return vertices, faces, z01.reshape(-1)


TERRAIN_LOW, TERRAIN_HIGH = np.array([125.0, 145.0, 165.0]), np.array([230.0, 205.0, 140.0])


def terrain_patches(vertices: np.ndarray, faces: np.ndarray, heights01: np.ndarray, *,
                    bands: int = 6, checker_m: float = 0.5):
    """Split a terrain mesh into single-colour meshes: ``bands`` height bands (low ground
    blue-grey to high ground sand) times a light / dark checker of ``checker_m`` squares (so that
    motion over flat ground shows).

    Args:
      vertices, faces, heights01: from :func:`terrain_mesh`.
      bands: number of height bands.
      checker_m: m, side of a checker square.

    Returns:
      A list of ``(vertices (V_k, 3), faces (F_k, 3), rgb (3,) uint8)``, each with only the
      vertices its faces use; together they hold every face once.
    """
    corners = vertices[faces]  # (F, 3, 3); the middle of a face's box is its grid cell's
    centre = 0.5 * (corners.min(1) + corners.max(1))
    h = heights01[faces]  # (F, 3); both triangles of a riser cell get the middle of its range
    band = np.minimum((0.5 * (h.min(1) + h.max(1)) * bands).astype(int), bands - 1)
    dark = (np.floor(centre[:, 0] / checker_m) + np.floor(centre[:, 1] / checker_m)) % 2
    key = band * 2 + dark.astype(int)
    out = []
    for k in np.unique(key):
        sel = faces[key == k]
        used, remap = np.unique(sel, return_inverse=True)
        t = (k // 2) / max(bands - 1, 1)
        rgb = (TERRAIN_LOW + (TERRAIN_HIGH - TERRAIN_LOW) * t) * (0.82 if k % 2 else 1.0)
        out.append((vertices[used], remap.reshape(-1, 3).astype(np.int32),
                    np.clip(rgb, 0, 255).astype(np.uint8)))
    return out


def _ramp(t: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Colours ``(N, 3)`` uint8 of ``t`` in ``[0, 1]`` along evenly spaced ``stops (K, 3)``."""
    t = np.clip(np.asarray(t, np.float64).reshape(-1), 0.0, 1.0) * (len(stops) - 1)
    k = np.minimum(t.astype(int), len(stops) - 2)
    f = (t - k)[:, None]
    return (stops[k] * (1 - f) + stops[k + 1] * f).astype(np.uint8)


SCAN_COLORS = np.array([[40, 60, 200], [40, 200, 220], [250, 230, 60]], np.float64)  # low..high
FOOTMAP_COLORS = np.array([[250, 170, 220], [230, 30, 150], [120, 0, 90]], np.float64)  # 0..w
FOOTMAP_SHOWN = 0.2  # foot-map points above this share of its peak are drawn
COMMAND_COLOR = (40, 200, 60)  # green: commanded velocity
VELOCITY_COLOR = (230, 60, 40)  # red: actual velocity


def _capsule(radius: float, half_length: float, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A capsule along z, centred at the origin (MuJoCo's ``size = (radius, half_length)``)."""
    rings = []
    for k in range(n // 2 + 1):  # bottom hemisphere, then top
        phi = -math.pi / 2 + math.pi * k / (n // 2)
        rings.append((radius * math.cos(phi), radius * math.sin(phi)
                      + (half_length if phi > 0 else -half_length)))
        if k == n // 4:  # the equator twice: the cylinder between the two hemispheres
            rings.append((radius, half_length))
    theta = np.linspace(0, 2 * math.pi, n, endpoint=False)
    verts = np.array([[r * math.cos(t), r * math.sin(t), z] for r, z in rings for t in theta])
    faces = []
    for ring in range(len(rings) - 1):
        for k in range(n):
            a, b = ring * n + k, ring * n + (k + 1) % n
            faces += [[a, b, b + n], [a, b + n, a + n]]
    return verts, np.array(faces, np.int32)


def _import_viser():
    """The ``viser`` module, or an ``ImportError`` that names the extra to install."""
    try:
        import viser
    except ImportError as e:
        raise ImportError('the browser viewer needs viser: pip install -e ".[viewer]" (or pip '
                          'install "viser>=1.1")') from e
    return viser


class WebViewer:
    """A ``viser`` server that shows a :class:`Player` and steers it from the browser.

    The scene is under one frame, ``/world``, which with "follow robot" on is shifted so that the
    robot's base (and the ground under it) stays at the origin: the camera keeps it in view
    while the user orbits. Nodes:

    * ``/world/terrain/<k>``: the terrain in a square of ``terrain_radius_m`` around the robot
      (re-cut when it walks off half of it), one mesh per colour (:func:`terrain_patches`);
    * ``/world/robot/<geom name>``: the robot's boxes, spheres and capsules, posed each frame;
    * ``/world/yaw_frame``: a frame at the base's position (on the ground, z 0) and yaw, which
      holds the three below;
    * ``/world/yaw_frame/scan``: the height-scan points, coloured by height (blue low, cyan at
      the spawn ground, yellow high);
    * ``/world/yaw_frame/footmap``: the foot position map, squares just above the scan where
      it exceeds 20 % of its peak, pale pink to dark magenta with its value;
    * ``/world/yaw_frame/velocity``: two arrows, green the command (above), red the actual base
      velocity; their length is 1 s of motion.

    Controls: Pause / Resume, Step (pauses, then one control step), sliders vx, vy and yaw rate
    (or heading), Stop (zero command), Reset, the terrain and level with "Load terrain", and
    toggles of the scan, the foot map, the arrows and following.

    Args:
      player: the :class:`Player`.
      host, port: where to serve (``port=0``: a free port; :attr:`port` says which).
      terrain_radius_m: m, half the side of the terrain square drawn.
      fps: pictures per second at most while running.
      realtime: step at the control rate (else as fast as the machine goes).

    Call :meth:`start` to step in a thread, :meth:`close` to stop (or use it as a context
    manager).
    """

    def __init__(self, player: Player, *, host: str = "0.0.0.0", port: int = 8080,
                 terrain_radius_m: float = 4.0, fps: float = 30.0, realtime: bool = True):
        viser = _import_viser()
        self.player = player
        self.terrain_radius_m = float(terrain_radius_m)
        self.fps, self.realtime = float(fps), bool(realtime)
        self.paused = False
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        # Plain lights, not viser's image-based lighting: that keeps the canvas nearly
        # transparent until its HDR image is processed (seconds in a GPU-less browser).
        scene = self.server.scene
        scene.configure_environment_map(None)
        scene.configure_default_lights(False)
        scene.add_light_hemisphere("/sky", sky_color=(255, 255, 255),
                                   ground_color=(120, 110, 100), intensity=2.5)
        scene.add_light_directional("/sun", intensity=1.6, cast_shadow=True,
                                    position=(-1.0, -0.6, 2.0))
        camera = self.server.initial_camera
        camera.position, camera.look_at, camera.up = (-1.1, -1.5, 0.9), (0.1, 0.0, 0.15), (0, 0, 1)
        camera.fov = math.radians(50.0)
        self.nodes: dict[str, Any] = {}
        self.gui: dict[str, Any] = {}
        self._render_lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._world_version = -1
        self._robot_nodes: list[Any] = []
        self._terrain_center: np.ndarray | None = None
        self._last_status = 0.0
        self._build_gui()
        self.update_scene()

    # --- the server ---------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The port served."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """``http://localhost:<port>``: where a browser on this machine (or at the end of an SSH
        tunnel, ``ssh -L <port>:localhost:<port> host``) opens the viewer."""
        return f"http://localhost:{self.port}"

    # --- the GUI ------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        from jaxloco import terrain as terrain_lib  # the names and levels (imports JAX, no work)

        gui, p = self.server.gui, self.player
        self.gui["status"] = gui.add_markdown("")
        pause = self.gui["pause"] = gui.add_button("Pause")
        pause.on_click(lambda _: self.set_paused(not self.paused))
        self.gui["step"] = gui.add_button("Step")
        self.gui["step"].on_click(lambda _: self.step_once())
        with gui.add_folder("Command (robot frame)"):
            names = ("vx (m/s)", "vy (m/s)",
                     "heading (rad)" if p.heading_commands else "yaw rate (rad/s)")
            for i, (key, label, (lo, hi)) in enumerate(zip(
                    ("vx", "vy", "wz"), names, p.command_ranges(), strict=True)):
                s = self.gui[key] = gui.add_slider(label, min=lo, max=hi, step=0.05,
                                                   initial_value=float(p.command[i]))
                s.on_update(lambda ev, i=i: self._set_command_entry(i, ev.target.value))
            self.gui["stop"] = gui.add_button("Stop")
            self.gui["stop"].on_click(lambda _: self.set_command(0.0, 0.0, 0.0))
        with gui.add_folder("World"):
            names = sorted(terrain_lib.GENERATORS)
            self.gui["terrain"] = gui.add_dropdown("terrain", names, initial_value=p.terrain)
            self.gui["level"] = gui.add_slider("level", min=0,
                                               max=terrain_lib.EVALUATION.num_levels - 1, step=1,
                                               initial_value=p.level)
            self.gui["load"] = gui.add_button("Load terrain")
            self.gui["load"].on_click(
                lambda _: self.load(self.gui["terrain"].value, int(self.gui["level"].value)))
            self.gui["reset"] = gui.add_button("Reset")
            self.gui["reset"].on_click(lambda _: self.reset())
        with gui.add_folder("Show"):
            for key, label in (("show_scan", "height scan"), ("show_footmap", "foot map"),
                               ("show_velocity", "velocity arrows"), ("follow", "follow robot")):
                self.gui[key] = gui.add_checkbox(label, initial_value=True)
                self.gui[key].on_update(lambda _: self.update_scene())

    def _set_command_entry(self, i: int, value: float) -> None:
        self.player.set_command(*[value if k == i else None for k in range(3)])
        self.update_scene()

    def set_command(self, vx: float, vy: float, third: float) -> None:
        """Set the command (robot frame: m/s, m/s, rad/s or heading rad) and the sliders."""
        for key, v in zip(("vx", "vy", "wz"), (vx, vy, third), strict=True):
            self.gui[key].value = float(v)  # calls the slider's callback, which sets the player's
        self.player.set_command(vx, vy, third)

    def set_paused(self, paused: bool) -> None:
        """Pause (no steps until resumed) or resume; the button reads what a click will do."""
        self.paused = bool(paused)
        self.gui["pause"].label = "Resume" if self.paused else "Pause"
        self.update_scene(force_status=True)

    def step_once(self) -> None:
        """Pause, then one control step."""
        if not self.paused:
            self.set_paused(True)
        self.player.step()
        self.update_scene(force_status=True)

    def reset(self) -> None:
        """The robot back at the spawn point."""
        self.player.reset()
        self.update_scene(force_status=True)

    def load(self, terrain: str, level: int) -> None:
        """Rebuild the world on ``(terrain, level)`` (seconds: the tile is generated with JAX);
        a bad choice is shown in the status line and changes nothing."""
        self.gui["status"].content = f"building **{terrain}** level {level} ..."
        try:
            self.player.load(terrain, level)
        except ValueError as e:
            self.gui["status"].content = f"error: {e}"
            return
        self.update_scene(force_status=True)

    # --- the scene ----------------------------------------------------------------------------

    def _build_world_nodes(self) -> None:
        """(Re)make the robot's nodes for the player's current model."""
        scene, model = self.server.scene, self.player.model
        for name in [n for n in self.nodes if n.startswith("/world/robot/")]:
            self.nodes.pop(name).remove()
        self._robot_nodes = []
        if "/world" not in self.nodes:
            self.nodes["/world"] = scene.add_frame("/world", show_axes=False)
        G = mujoco.mjtGeom
        for g in robot_geoms(model, self.player.index.trunk_body):
            name = f"/world/robot/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or g}"
            size, rgba = model.geom_size[g], model.geom_rgba[g]
            color = tuple(int(255 * c) for c in rgba[:3])
            kind = int(model.geom_type[g])  # an int: mjtGeom members are not found by `in`
            if kind == G.mjGEOM_BOX:
                node = scene.add_box(name, color=color, dimensions=tuple(2 * size))
            elif kind == G.mjGEOM_SPHERE:
                node = scene.add_icosphere(name, radius=float(size[0]), color=color)
            elif kind in (int(G.mjGEOM_CAPSULE), int(G.mjGEOM_CYLINDER)):  # both as capsules
                verts, faces = _capsule(float(size[0]), float(size[1]))
                node = scene.add_mesh_simple(name, verts, faces, color=color)
            else:  # meshes, ellipsoids: a small sphere marks the geom's centre
                node = scene.add_icosphere(name, radius=0.02, color=color)
            self.nodes[name] = node
            self._robot_nodes.append(node)
        self._terrain_center = None

    def _update_terrain(self, W_base: np.ndarray) -> None:
        xy = np.asarray(W_base[:2], np.float64)
        if (self._terrain_center is not None
                and np.max(np.abs(xy - self._terrain_center)) < self.terrain_radius_m / 2):
            return
        p, scene = self.player, self.server.scene
        verts, faces, z01 = terrain_mesh(p.model, p.index.terrain_geom, xy, self.terrain_radius_m)
        for name in [n for n in self.nodes if n.startswith("/world/terrain/")]:
            self.nodes.pop(name).remove()
        for k, (v, f, rgb) in enumerate(terrain_patches(verts, faces, z01)):
            name = f"/world/terrain/{k}"
            self.nodes[name] = scene.add_mesh_simple(name, v, f, color=tuple(int(c) for c in rgb),
                                                     flat_shading=True, cast_shadow=False)
        self._terrain_center = xy

    def update_scene(self, force_status: bool = False) -> SceneFrame:
        """Draw the player's state now: pose the robot's nodes, move the scan, foot map and
        arrows, re-cut the terrain when needed, and (at most 5 times a second, or when
        ``force_status``) rewrite the status text.

        Returns:
          The :class:`SceneFrame` drawn.
        """
        with self.player.lock, self._render_lock:  # no step or world swap while drawing
            f = scene_frame(self.player)
            scene = self.server.scene
            with self.server.atomic():
                if self._world_version != self.player.world_version:
                    self._build_world_nodes()
                    self._world_version = self.player.world_version
                self._update_terrain(f.W_base)
                follow = bool(self.gui["follow"].value)
                ground = f.W_base[2] - self.player.spec.start_height  # about the feet's height
                self.nodes["/world"].position = -np.array([f.W_base[0], f.W_base[1], ground]) \
                    if follow else (0.0, 0.0, 0.0)
                for node, pos, quat in zip(self._robot_nodes, f.geom_pos, f.geom_quat,
                                           strict=True):
                    node.position, node.wxyz = pos, quat
                self._update_overlays(scene, f)
            now = time.perf_counter()
            if force_status or now - self._last_status > 0.2:
                self.gui["status"].content = self.status_text(f)
                self._last_status = now
        return f

    def _update_overlays(self, scene, f: SceneFrame) -> None:
        """The scan, the foot map and the velocity arrows, in a frame that follows the base's
        position and yaw (so that they move with one pose update, as the robot's geoms do)."""
        spec = self.player.spec
        c, s = math.cos(f.yaw), math.sin(f.yaw)
        to_yaw = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> yaw frame
        ground = np.array([f.W_base[0], f.W_base[1], -0.02])  # the frame's origin, 2 cm lower
        local = ((f.scan.reshape(-1, 3) - ground) @ to_yaw.T).astype(np.float32)
        height = (f.scan[..., 2] - f.W_base[2] + spec.start_height).reshape(-1)  # 0: spawn ground
        colors = _ramp((height + 0.3) / 0.6, SCAN_COLORS)
        fm_value = f.footmap.reshape(-1) / spec.footmap_weight
        on = fm_value > FOOTMAP_SHOWN  # only the points near a foot, so the scan stays readable
        fm_points = local[on] + np.array([0.0, 0.0, 0.03], np.float32)
        fm_colors = _ramp(fm_value[on], FOOTMAP_COLORS)
        flat = np.array([1.0, 1.0, 0.0])
        up = np.array([0.0, 0.0, f.W_base[2] + 0.2])  # the command above the actual velocity
        low = np.array([0.0, 0.0, f.W_base[2] + 0.12])
        arrows = np.stack([[up, up + to_yaw @ (f.W_command_vel * flat)],
                           [low, low + to_yaw @ (f.W_vel * flat)]]).astype(np.float32)
        if "/world/yaw_frame" not in self.nodes:
            self.nodes["/world/yaw_frame"] = scene.add_frame("/world/yaw_frame",
                                                             show_axes=False)
            self.nodes["/world/yaw_frame/scan"] = scene.add_point_cloud(
                "/world/yaw_frame/scan", local, colors, point_size=0.025, point_shape="circle",
                precision="float32")
            self.nodes["/world/yaw_frame/velocity"] = scene.add_arrows(
                "/world/yaw_frame/velocity", arrows,
                np.array([COMMAND_COLOR, VELOCITY_COLOR], np.uint8), shaft_radius=0.012,
                head_radius=0.03, head_length=0.06)
        else:
            scan = self.nodes["/world/yaw_frame/scan"]
            scan.points, scan.colors = local, colors
            self.nodes["/world/yaw_frame/velocity"].points = arrows
        frame = self.nodes["/world/yaw_frame"]
        frame.position = (f.W_base[0], f.W_base[1], 0.0)
        frame.wxyz = (math.cos(f.yaw / 2), 0.0, 0.0, math.sin(f.yaw / 2))
        # the number of foot-map points changes: a new node each time (same name, replaced)
        shown = bool(len(fm_points)) and bool(self.gui["show_footmap"].value)
        if not len(fm_points):  # a cloud needs a point: one, hidden
            fm_points, fm_colors = local[:1], np.zeros((1, 3), np.uint8)
        self.nodes["/world/yaw_frame/footmap"] = scene.add_point_cloud(
            "/world/yaw_frame/footmap", fm_points, fm_colors, point_size=0.025,
            point_shape="square", precision="float32", visible=shown)
        for key, name in (("show_scan", "/world/yaw_frame/scan"),
                          ("show_velocity", "/world/yaw_frame/velocity")):
            self.nodes[name].visible = bool(self.gui[key].value)

    def status_text(self, f: SceneFrame) -> str:
        """The status line (Markdown): state, time, terrain, command and the actual velocity."""
        p = self.player
        third = "heading" if p.heading_commands else "yaw rate"
        return (f"**{'paused' if self.paused else 'running'}** t = {f.time:.2f} s "
                f"(step {f.steps}), {p.terrain} level {p.level}, falls {f.falls}\n\n"
                f"command: vx {p.command[0]:+.2f} m/s, vy {p.command[1]:+.2f} m/s, "
                f"{third} {p.command[2]:+.2f}\n\n"
                f"actual: vx {f.B_vel[0]:+.2f} m/s, vy {f.B_vel[1]:+.2f} m/s, "
                f"yaw rate {f.yaw_rate:+.2f} rad/s")

    # --- running ------------------------------------------------------------------------------

    def start(self) -> WebViewer:
        """Step the player in a daemon thread (real time, ``spec.dt`` per step) until
        :meth:`close`; returns ``self``."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="jaxloco-web", daemon=True)
            self._thread.start()
        return self

    def _loop(self) -> None:
        try:
            self._run()
        except Exception as e:  # say so in the page and on stderr, paused, instead of dying mute
            import traceback

            traceback.print_exc()
            self.paused = True
            self.gui["pause"].label = "Resume"
            self.gui["status"].content = f"error in the stepping thread: {e!r} (paused)"

    def _run(self) -> None:
        dt = self.player.spec.dt
        next_step, last_draw = time.perf_counter(), 0.0
        while not self._stop.is_set():
            if self.paused:
                self._stop.wait(0.05)
                next_step = time.perf_counter()
                continue
            self.player.step()
            now = time.perf_counter()
            if now - last_draw >= 1.0 / self.fps:
                self.update_scene()
                last_draw = now
            if self.realtime:  # never ahead of real time; at most 5 steps of catching up
                next_step = max(next_step + dt, time.perf_counter() - 5 * dt)
                self._stop.wait(max(0.0, next_step - time.perf_counter()))

    def close(self) -> None:
        """Stop the stepping thread and the server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None
        self.server.stop()

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_web(policy: Policy, meta: dict, terrain: str = "flat", level: int = 0,
            command: Sequence[float] = (0.0, 0.0, 0.0), *, host: str = "0.0.0.0",
            port: int = 8080, length_m: float = WEB_WORLD_LENGTH_M) -> None:
    """Serve the browser viewer of a policy until Ctrl-C (prints the URL).

    Args:
      policy, meta: from :func:`jaxloco.play.load_policy`.
      terrain, level: the starting world (changed from the browser).
      command: ``(3,)`` the starting command, robot frame (m/s, m/s, rad/s or heading rad).
      host, port: where to serve (``0.0.0.0``: every interface; ``127.0.0.1``: this machine
        only, e.g. behind an SSH tunnel). A port in use moves to the next free one.
      length_m: m of terrain along +x.

    Raises:
      ImportError: viser is not installed (the message names the extra).
      ValueError: an unknown terrain or a level outside 0..9.
    """
    _import_viser()  # before the world is built
    player = Player(policy, meta, terrain, level, command, length_m=length_m)
    viewer = WebViewer(player, host=host, port=port)
    print(f"web viewer: {viewer.url}  (Ctrl-C stops)\n  from another machine: "
          + (f"http://{socket.gethostname()}:{viewer.port}, or " if host != "127.0.0.1" else "")
          + f"ssh -L {viewer.port}:localhost:{viewer.port} {socket.gethostname()} and open "
          f"{viewer.url}", flush=True)
    viewer.start()
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
