"""``jaxloco-play``: play a policy in plain MuJoCo (the C engine), the viewer with keyboard
commands or headless (``python examples/play.py`` in a checkout runs the same).

    jaxloco-play policies/flat-mlp                        # viewer (needs a display)
    jaxloco-play exported/flat-mlp --terrain stones --level 5
    jaxloco-play exported/flat-mlp/policy.onnx --headless --duration 10 \
        --command 1 0 0 --json out.json --video out.gif               # no JAX on flat ground

POLICY is a training run directory (run through JAX), a directory written by
``examples/export_policy.py --onnx`` or its ``policy.onnx`` (numpy + mujoco + onnxruntime only;
terrains other than flat are generated with jaxloco.terrain, which uses JAX). Viewer keys:
up / down arrow forward speed, page up / page down sideways, left / right arrow yaw rate, end
stops. ``--headless`` runs ``--command vx vy wz`` (world frame; the robot starts facing +x) for
``--duration`` s and prints (and with ``--json`` writes) distance_m, mean_speed_mps, fell and
seconds. ``--video`` (.gif, or .mp4 with imageio) needs an OpenGL context (MUJOCO_GL=egl or
osmesa without a display).

    jaxloco-play policies/flat-mlp --web                  # a browser viewer (no display needed)

``--web`` serves the viewer in a browser (viser, the ``viewer`` extra) and prints its URL: the
robot, the terrain, the height scan and the foot map, the commanded and actual velocity; pause,
step, the command, the terrain and level. ``--port`` (default 8080; a busy one moves to the next
free) and ``--host`` (default 0.0.0.0, every interface; 127.0.0.1 behind an SSH tunnel).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from jaxloco import play
from jaxloco.policy import Policy
from jaxloco.scripts import _help as help_lib

__all__ = ["main"]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=help_lib.HelpFormatter,
                                prog="play.py", add_help=False)
    p.add_argument("-h", "--help", action="help", help="this help")
    p.add_argument("policy", type=Path, help="run directory, export directory or .onnx file")
    p.add_argument("--step", type=int,
                   help="checkpoint step of a run directory (default: the newest)")
    p.add_argument("--terrain", default="flat", help="a jaxloco terrain name")
    p.add_argument("--level", type=int, default=0, help="difficulty level 0..9")
    p.add_argument("--headless", action="store_true", help="no viewer: a fixed command")
    p.add_argument("--command", nargs=3, type=float, metavar=("VX", "VY", "WZ"),
                   help="m/s, m/s, rad/s (default: 1 0 0 headless, 0 0 0 in a viewer)")
    p.add_argument("--duration", type=float, default=20.0, help="s, headless run length")
    p.add_argument("--json", type=Path, help="write the headless result here (default: none)")
    p.add_argument("--video", type=Path,
                   help="headless: also render a .gif or .mp4 (default: none)")
    p.add_argument("--zero", action="store_true", help="replace the policy by zero actions")
    p.add_argument("--web", action="store_true", help="a browser viewer (viser); prints its URL")
    p.add_argument("--port", type=int, default=8080,
                   help="--web: port (a busy one moves to the next free)")
    p.add_argument("--host", default="0.0.0.0",
                   help="--web: interface (127.0.0.1 for this machine only)")
    p.add_argument("--native-ccd", action="store_true",
                   help="collide with MuJoCo's native CCD, its default (the player turns it off: "
                        "jaxloco.play.player_model)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run ``jaxloco-play`` with ``argv`` (default: the process's arguments).

    Args:
      argv: the arguments after the program name.

    Returns:
      The exit status: 0 done, 2 a bad argument or policy path (one line on stderr).
    """
    args = parse_args(argv)
    try:
        policy, meta = play.load_policy(args.policy, args.step)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.zero:
        policy = play.zero_policy()
    if args.video is not None and args.video.suffix not in (".gif", ".mp4"):
        print(f"error: argument --video is {str(args.video)!r}; expected a .gif or .mp4 file",
              file=sys.stderr)
        return 2
    if args.web:
        return _web(args, policy, meta)
    command = args.command
    speed = max(1.0, abs(command[0]) + abs(command[1])) if command else 1.0
    try:
        model, spawn = play.load_world(meta, args.terrain, args.level, policy.directory,
                                       length_m=max(16.0, 8.0 + speed * args.duration))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.headless:
        if not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
            print("error: no display for the viewer; use --headless", file=sys.stderr)
            return 2
        play.run_viewer(policy, meta, model, spawn, command or (0.0, 0.0, 0.0),
                        native_ccd=args.native_ccd)
        return 0
    frames, on_frame, every = [], None, 2  # 25 frames per second at 50 Hz control
    if args.video is not None:
        renderer, camera, option = _renderer(model)
        count = [0]

        def on_frame(data):
            if count[0] % every == 0:
                renderer.update_scene(data, camera, scene_option=option)
                frames.append(renderer.render().copy())
            count[0] += 1

    result = play.run_headless(policy, meta, model, spawn, command or (1.0, 0.0, 0.0),
                               args.duration, on_frame=on_frame, native_ccd=args.native_ccd)
    result.update(terrain=args.terrain, level=args.level)
    text = json.dumps(result, indent=1)
    print(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    if frames:
        spec = play.PolicySpec.from_metadata(meta)
        play.write_video(frames, args.video, fps=1.0 / (every * spec.dt))
        print(f"wrote {args.video}")
    return 0


def _web(args: argparse.Namespace, policy: Policy, meta: dict) -> int:
    """``--web``: serve the browser viewer until Ctrl-C."""
    try:
        play.run_web(policy, meta, args.terrain, args.level, args.command or (0.0, 0.0, 0.0),
                     host=args.host, port=args.port)
    except (ImportError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def _renderer(model):
    import mujoco

    renderer = mujoco.Renderer(model, height=240, width=320)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    camera.distance, camera.elevation, camera.azimuth = 2.0, -20.0, 120.0
    option = mujoco.MjvOption()
    for g in range(4):  # the robot's collision geoms are group 3, hidden by default
        option.geomgroup[g] = 1
    return renderer, camera, option


if __name__ == "__main__":
    sys.exit(main())
