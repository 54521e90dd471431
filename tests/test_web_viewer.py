"""The browser viewer (``jaxloco.play.WebViewer``, viser) of the committed flat policy.

Without a browser: the scene it builds from a world state (the robot's geoms where MuJoCo has
them, the height scan, the foot map, the velocity arrows, the terrain), what its GUI callbacks do
to the player (command, pause, step, reset, terrain), its stepping thread and the command line's
``--web``. With a real headless Chromium, driven over the DevTools protocol: the page draws the
robot on the terrain (a screenshot is checked), and clicking Pause stops the robot, Step moves it
one control step and typing a speed changes the command. That test skips, with the reason, where
no Chromium is installed (``make test`` installs one as root with apt-get).
"""

from __future__ import annotations

import base64
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("viser")

from jaxloco import play  # noqa: E402
from jaxloco.play._web import (  # noqa: E402
    FOOTMAP_SHOWN,
    Player,
    WebViewer,
    scene_frame,
    terrain_mesh,
    terrain_patches,
)
from jaxloco.policy import Policy  # noqa: E402

# a committed policy played in C MuJoCo, the example script and a browser: all of it slow
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
FLAT = ROOT / "policies" / "flat-mlp"


@pytest.fixture(scope="module")
def flat():
    """The committed flat policy and an 8 m flat world, loaded once."""
    policy, meta = play.load_policy(FLAT)
    return policy, meta, play.load_world(meta, "flat", 0, FLAT, length_m=8.0)


@pytest.fixture
def viewer(flat):
    """A viewer of the flat policy on a free local port, not stepping (tests step it)."""
    policy, meta, world = flat
    v = WebViewer(Player(policy, meta, "flat", 0, (0.5, 0.0, 0.0), world=world, length_m=8.0),
                  host="127.0.0.1", port=0)
    yield v
    v.close()


def _world_points(frame_node, points):
    """Points of a child of ``/world/yaw_frame`` in the world (the frame's yaw and position)."""
    w, _, _, z = frame_node.wxyz
    yaw = 2 * math.atan2(z, w)
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(points, np.float64)
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], p[:, 2]], -1) \
        + np.asarray(frame_node.position)


def test_the_scene_is_the_world_state(viewer):
    player = viewer.player
    for _ in range(25):  # walking: the legs apart, the base moving
        player.step()
    f = viewer.update_scene()
    d, model = player.data, player.model
    # one node per robot geom, where MuJoCo has it
    robot = {n: h for n, h in viewer.nodes.items() if n.startswith("/world/robot/")}
    assert len(robot) == len(f.geom_ids) == 25  # trunk, 4 x (hip, thigh, calf, knee, shin, foot)
    trunk = viewer.nodes["/world/robot/trunk"]
    g = player.index.trunk_body
    np.testing.assert_allclose(trunk.position, d.xpos[g], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(np.stack([h.wxyz for h in robot.values()]), axis=1),
                               1.0, atol=1e-6)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(trunk.wxyz, np.float64))
    np.testing.assert_allclose(R, d.xmat[g], atol=1e-6)
    foot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "RL_foot")
    np.testing.assert_allclose(viewer.nodes["/world/robot/RL_foot"].position, d.geom_xpos[foot],
                               atol=1e-6)
    # the scan: 17 x 11 points on the flat ground (2 cm above it), around the base
    frame = viewer.nodes["/world/yaw_frame"]
    scan = _world_points(frame, viewer.nodes["/world/yaw_frame/scan"].points)
    assert scan.shape == (187, 3)
    np.testing.assert_allclose(scan[:, 2], 0.02, atol=1e-5)
    np.testing.assert_allclose(scan[:, :2].mean(0), d.qpos[0:2], atol=1e-4)
    np.testing.assert_allclose(scan, f.scan.reshape(-1, 3) + [0, 0, 0.02], atol=1e-4)
    # the foot map: the points where it exceeds its threshold, at least one near each foot
    fm = _world_points(frame, viewer.nodes["/world/yaw_frame/footmap"].points)
    on = f.footmap.reshape(-1) > FOOTMAP_SHOWN * player.spec.footmap_weight
    assert len(fm) == on.sum() >= 4
    feet = d.geom_xpos[[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
                        for leg in ("FR", "FL", "RR", "RL")]]
    nearest = np.linalg.norm(fm[None, :, :2] - feet[:, None, :2], axis=-1).min(1)
    assert np.all(nearest < 0.1), nearest  # the scan grid's spacing
    # the arrows: the command (0.5 m/s ahead, turned by the yaw) and the base's velocity
    arrows = _world_points(frame, viewer.nodes["/world/yaw_frame/velocity"].points.reshape(-1, 3))
    arrows = arrows.reshape(2, 2, 3)
    yaw = float(play.yaw_of(d.qpos[3:7]))
    np.testing.assert_allclose(arrows[0, 1] - arrows[0, 0],
                               [0.5 * math.cos(yaw), 0.5 * math.sin(yaw), 0.0], atol=1e-5)
    np.testing.assert_allclose(arrows[1, 1] - arrows[1, 0], [*d.qvel[0:2], 0.0], atol=1e-5)
    np.testing.assert_allclose(arrows[0, 0], d.qpos[0:3] + [0, 0, 0.2], atol=1e-5)
    # the terrain: meshes in a square around the robot (re-cut when it has walked half of it)
    r = viewer.terrain_radius_m
    terrain = [h for n, h in viewer.nodes.items() if n.startswith("/world/terrain/")]
    verts = np.concatenate([h.vertices for h in terrain])
    rel = verts[:, :2] - d.qpos[0:2]
    assert np.all(rel.min(0) < -r / 2) and np.all(rel.max(0) > r / 2)
    assert np.all(np.abs(rel) <= 1.5 * r)
    np.testing.assert_allclose(verts[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(viewer.nodes["/world"].position,
                               -np.array([*d.qpos[0:2], d.qpos[2] - player.spec.start_height]),
                               atol=1e-5)
    assert "running" in viewer.gui["status"].content and "flat level 0" in \
        viewer.status_text(scene_frame(player))


def test_the_gui_steers_the_player(viewer, flat):
    player = viewer.player
    viewer.gui["vx"].value = 0.3  # what a slider moved in the browser does
    viewer.gui["wz"].value = -0.4
    np.testing.assert_allclose(player.command, [0.3, 0.0, -0.4])
    # the joystick command turns with the robot into the stored (world-frame) command
    player.data.qpos[3:7] = [math.cos(0.25), 0.0, 0.0, math.sin(0.25)]  # yaw 0.5 rad
    np.testing.assert_allclose(player.stored_command(),
                               [0.3 * math.cos(0.5), 0.3 * math.sin(0.5), -0.4], atol=1e-9)
    player.reset()
    viewer.gui["stop"].value = True  # a click
    np.testing.assert_allclose(player.command, 0.0)
    np.testing.assert_allclose([viewer.gui[k].value for k in ("vx", "vy", "wz")], 0.0)
    # pause, step, resume
    viewer.gui["pause"].value = True
    assert viewer.paused and viewer.gui["pause"].label == "Resume"
    steps = player.steps
    viewer.gui["step"].value = True
    assert player.steps == steps + 1 and viewer.paused
    viewer.gui["pause"].value = True
    assert not viewer.paused and viewer.gui["pause"].label == "Pause"
    # a fall puts the robot back at the spawn point and is counted
    player.data.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    assert player.step() is not None and player.falls == 1
    np.testing.assert_allclose(player.data.qpos[0:2], player.W_spawn[0:2])
    # reset
    player.data.qpos[0] += 1.0
    viewer.gui["reset"].value = True
    np.testing.assert_allclose(player.data.qpos[0:3],
                               player.W_spawn + [0, 0, player.spec.start_height])
    # another terrain: a bad choice is an error line and changes nothing; a good one rebuilds
    version = player.world_version
    viewer.load("lava", 3)
    assert viewer.gui["status"].content.startswith("error:") and player.world_version == version
    viewer.gui["terrain"].value, viewer.gui["level"].value = "stairs_up", 4
    viewer.gui["load"].value = True
    assert (player.terrain, player.level, player.world_version) == ("stairs_up", 4, version + 1)
    heights = np.concatenate([h.vertices[:, 2] for n, h in viewer.nodes.items()
                              if n.startswith("/world/terrain/")])
    assert np.ptp(heights) > 0.2  # steps, not flat ground
    assert "stairs_up level 4" in viewer.gui["status"].content
    player.step()  # the new world steps


def test_the_stepping_thread_runs_in_real_time_and_stops(viewer):
    player = viewer.player
    t0, steps = time.perf_counter(), player.steps
    viewer.start()
    time.sleep(0.6)
    viewer.set_paused(True)
    elapsed, done = time.perf_counter() - t0, player.steps - steps
    assert 3 <= done <= elapsed / player.spec.dt + 2  # never faster than real time
    time.sleep(0.2)
    paused_at = player.steps
    time.sleep(0.3)
    assert player.steps == paused_at
    thread = viewer._thread
    viewer.close()
    assert not thread.is_alive()


def test_an_error_in_the_stepping_thread_pauses_and_says_so(viewer, capsys):
    def broken(*_):
        raise RuntimeError("the policy broke")

    viewer.player.sim.policy = Policy("broken", act=broken, backend="constant")
    viewer.start()
    t0 = time.perf_counter()
    while viewer._thread.is_alive() and time.perf_counter() - t0 < 10:
        time.sleep(0.02)
    assert not viewer._thread.is_alive() and viewer.paused
    assert "the policy broke" in viewer.gui["status"].content
    assert viewer.gui["pause"].label == "Resume"
    assert "RuntimeError: the policy broke" in capsys.readouterr().err


def test_terrain_mesh_reads_the_heightfield(flat):
    model, _ = play.load_world(flat[1], "stairs_up", 6, None, length_m=8.0)
    index = play.world_index(model, play.PolicySpec.from_metadata(flat[1]))
    W_xy = np.array([[4.0 + dx, 4.0 + dy] for dx in (-2.6, 0.0, 1.7) for dy in (-2.2, 0.4)])
    verts, faces, z01 = terrain_mesh(model, index.terrain_geom, (4.0, 4.0), 3.0)
    assert faces.max() < len(verts) and np.all((z01 >= 0) & (z01 <= 1))
    # the mesh's heights at grid points agree with MuJoCo's ray casts there
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    k = [np.argmin(np.linalg.norm(verts[:, :2] - p, axis=1)) for p in W_xy]
    rays = play.terrain_heights(model, d, index, verts[k, :2])
    np.testing.assert_allclose(verts[k, 2], rays, atol=1e-3)
    # counter-clockwise from above: upward normals
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)
    patches = terrain_patches(verts, faces, z01)
    assert sum(len(f) for _, f, _ in patches) == len(faces) and len(patches) > 2


def test_play_web_prints_the_url_and_stops_on_ctrl_c():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "examples" / "play.py"), str(FLAT), "--web", "--port", "0",
         "--host", "127.0.0.1", "--zero"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, env=env, cwd=ROOT)
    try:
        url, lines, t0 = None, [], time.time()
        while url is None and time.time() - t0 < 120:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("web viewer: "):
                url = line.split()[2]
        assert url is not None and url.startswith("http://localhost:"), "".join(lines)
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "<html" in page.lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- a headless Chromium over the DevTools protocol -------------------------------------------


def _chromium() -> str | None:
    for name in (os.environ.get("JAXLOCO_BROWSER"), "chromium", "chromium-browser",
                 "google-chrome", "google-chrome-stable"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


class Chromium:
    """A headless Chromium (its own profile in a temporary directory) and one page of it, driven
    over the DevTools protocol: ``call`` a method, ``js`` an expression, ``screenshot``."""

    def __init__(self, executable: str, width: int, height: int):
        from websockets.sync.client import connect

        self.profile = tempfile.mkdtemp(prefix="jaxloco-chromium-")
        self.proc = subprocess.Popen(
            [executable, "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--no-default-browser-check", "--remote-debugging-port=0",
             f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
             "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        port_file, t0 = Path(self.profile) / "DevToolsActivePort", time.time()
        while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
            if self.proc.poll() is not None or time.time() - t0 > 60:
                self.close()
                raise RuntimeError("Chromium did not start: " + self.stderr_tail)
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list").read())
        page = next(p for p in pages if p["type"] == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self._id = 0
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    @property
    def stderr_tail(self) -> str:
        if self.proc.poll() is None:
            return "(still running)"
        return self.proc.stderr.read().decode(errors="replace")[-1500:]

    def call(self, method: str, timeout: float = 60.0, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:  # events between come and go unread
            msg = json.loads(self.ws.recv(timeout=timeout))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    def js(self, expression: str):
        out = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                        awaitPromise=True)
        if "exceptionDetails" in out:
            raise RuntimeError(f"{expression}: {out['exceptionDetails']}")
        return out["result"].get("value")

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def wait_for(self, expression: str, timeout: float = 60.0):
        t0 = time.time()
        while time.time() - t0 < timeout:
            value = self.js(expression)
            if value:
                return value
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout} s waiting for {expression}")

    def close(self) -> None:
        if getattr(self, "ws", None) is not None:
            self.ws.close()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # the browser and its helpers
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        shutil.rmtree(self.profile, ignore_errors=True)


def _button(text: str) -> str:
    """A JS expression: the page's button reading ``text`` (or undefined)."""
    return f"[...document.querySelectorAll('button')].find(b => b.textContent.trim() === {text!r})"


# Where the scene is in the screenshot: left of the control panel, below the browser warning.
SCENE = (slice(170, 560), slice(330, 860))


def _drawn(img: np.ndarray) -> dict[str, float]:
    """Shares of the scene's pixels in the robot trunk's orange, the terrain's blue-grey and the
    scan's green (its cyan as drawn), and the pixels' standard deviation."""
    px = img[SCENE].astype(int)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return {
        "std": float(px.std()),
        "trunk": float(np.mean((r > 150) & (r - g > 25) & (g - b > 25))),
        "terrain": float(np.mean((b - r > 10) & (b < 235) & (np.abs(g - b) < 40))),
        "scan": float(np.mean((g - r > 40) & (g - b > 40))),
    }


def test_a_headless_browser_shows_and_steers_the_viewer(flat, tmp_path):
    executable = _chromium()
    if executable is None:
        pytest.skip("no Chromium (apt-get install chromium, or JAXLOCO_BROWSER=/path/to/chrome)")
    policy, meta, world = flat
    player = Player(policy, meta, "flat", 0, (0.5, 0.0, 0.0), world=world, length_m=8.0)
    for _ in range(25):
        player.step()
    with WebViewer(player, host="127.0.0.1", port=0, fps=10.0) as viewer:
        viewer.start()
        try:
            t_start = time.time()
            browser = Chromium(executable, 1200, 720)
            print(f"\nbrowser: Chromium started in {time.time() - t_start:.1f} s")
        except RuntimeError as e:
            pytest.skip(f"{executable} does not start headless here: {e}")
        try:
            t0 = time.time()
            browser.call("Page.navigate", url=viewer.url)
            browser.wait_for(f"!!document.querySelector('canvas') && !!{_button('Pause')}")
            print(f"browser: the controls are there {time.time() - t0:.1f} s after opening")
            # the first frames: the scene arrives over the websocket, software WebGL draws it
            while True:
                img = browser.screenshot()
                shares = _drawn(img)
                if shares["trunk"] > 0.003 and shares["terrain"] > 0.1 and shares["scan"] > 0.002 \
                        or time.time() - t0 > 60:
                    break
                time.sleep(0.3)
            print(f"\nbrowser: the scene drawn {time.time() - t0:.1f} s after opening the page, "
                  f"{shares}")
            from PIL import Image

            Image.fromarray(img).save(tmp_path / "viewer.png")
            assert shares["std"] > 20, (shares, tmp_path / "viewer.png")
            assert shares["trunk"] > 0.003, (shares, tmp_path / "viewer.png")  # the robot
            assert shares["terrain"] > 0.1, (shares, tmp_path / "viewer.png")  # the ground
            assert shares["scan"] > 0.002, (shares, tmp_path / "viewer.png")  # the height scan
            # Pause: the robot stops and the button offers Resume
            assert player.steps > 25 and not viewer.paused
            browser.js(f"{_button('Pause')}.click()")
            browser.wait_for(f"!!{_button('Resume')}", timeout=20)
            assert viewer.paused
            steps = player.steps
            time.sleep(0.5)
            assert player.steps == steps
            browser.js(f"{_button('Step')}.click()")
            t1 = time.time()
            while player.steps == steps and time.time() - t1 < 20:
                time.sleep(0.05)
            time.sleep(0.3)
            assert player.steps == steps + 1 and viewer.paused
            # typing a speed into vx's box changes the command
            browser.js("(() => { const label = [...document.querySelectorAll('label')]"
                       ".find(e => e.textContent.trim() === 'vx (m/s)'); let row = label;"
                       " while (!row.querySelector('input[inputmode=decimal]'))"
                       " row = row.parentElement;"
                       " const box = row.querySelector('input[inputmode=decimal]');"
                       " box.focus(); box.select(); })()")
            browser.call("Input.insertText", text="0.25")
            browser.call("Input.dispatchKeyEvent", type="keyDown", key="Enter", code="Enter",
                         windowsVirtualKeyCode=13)
            browser.call("Input.dispatchKeyEvent", type="keyUp", key="Enter", code="Enter",
                         windowsVirtualKeyCode=13)
            t1 = time.time()
            while player.command[0] != pytest.approx(0.25) and time.time() - t1 < 20:
                time.sleep(0.05)
            assert player.command[0] == pytest.approx(0.25)
            browser.js(f"{_button('Resume')}.click()")
            t1 = time.time()
            while player.steps <= steps + 1 and time.time() - t1 < 20:
                time.sleep(0.05)
            assert player.steps > steps + 1 and not viewer.paused
            print(f"browser: done {time.time() - t0:.1f} s after opening the page")
        finally:
            browser.close()
