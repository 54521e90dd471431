"""The same states stepped once in C MuJoCo and in MJX: where the two engines part.

    python examples/sim2sim_step.py policies/paper-footmap-attention --terrain stairs_down \\
        --level 3 --num-robots 4 --duration 10 --seed 1            # about 3 minutes on a CPU

The states are those C MuJoCo visits when the policy walks the evaluation's tile (``--record``:
with MuJoCo's native CCD, its default, or the player's setting). From each state and the action
the policy took there, one control step (``substeps`` physics steps of the PD law) runs in MJX
(``impl="jax"``, float32) and in C MuJoCo under each setting of ``--variants``: ``native`` (the
native CCD), ``player`` (``jaxloco.play.player_model``: native CCD off), ``iterationsN`` (the
player's setting with N solver and line-search iterations instead of the model's 1 and 5). Both
start from C's ``qacc_warmstart``. Printed per variant: how far the base's linear and angular
velocity after the step are from MJX's (median and 90th percentile), over all states, the states
whose C MuJoCo foot contacts (native CCD) are all within 5 degrees of vertical, and those with a
foot contact normal more than 30 degrees off; and C MuJoCo's contacts per touching foot.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np


def record(policy, spec, model, qpos0, W_cmd, steps, native_ccd):
    """``(qpos, qvel, qacc_warmstart, action)`` of every standing robot before every step."""
    from jaxloco import play

    sim = play.Simulation(policy, spec, model, qpos0, W_cmd, native_ccd=native_ccd)
    out = []
    for _ in range(steps):
        obs = sim.observations()
        act = np.clip(np.asarray(policy.act(*obs), np.float64), -spec.action_clip,
                      spec.action_clip)
        for i, d in enumerate(sim.datas):
            if sim.fell[i] is None:
                out.append((d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), act[i]))
        sim.step()
    return [np.stack(x) for x in zip(*out, strict=True)]


def c_steps(model, spec, index, qpos, qvel, warm, act):
    """``(S, nq + nv)`` after one control step from each state in C MuJoCo."""
    import mujoco

    from jaxloco import play

    out = np.zeros((qpos.shape[0], model.nq + model.nv))
    d = mujoco.MjData(model)
    for s in range(qpos.shape[0]):
        mujoco.mj_resetData(model, d)
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos[s], qvel[s], warm[s]
        mujoco.mj_forward(model, d)
        d.qacc_warmstart[:] = warm[s]
        for _ in range(spec.substeps):
            d.ctrl[index.actuator_ids] = play.pd_torque(spec, act[s], d.qpos[index.qpos_adr],
                                                        d.qvel[index.qvel_adr])
            mujoco.mj_step(model, d)
        out[s] = np.concatenate([d.qpos, d.qvel])
    return out


def mjx_steps(env, qpos, qvel, warm, act, batch=512):
    """``(S, nq + nv)`` after one control step from each state in MJX (the env's nominal robot)."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from jaxloco import robot

    idx, rc, sub = env.index, env.config.robot, env.config.substeps

    @jax.jit
    def step(qp, qv, ws, a):
        def one(qp, qv, ws, a):
            d = env._data0.replace(qpos=qp, qvel=qv, qacc_warmstart=ws)

            def substep(d, _):
                tau = robot.pd_torque(a, d.qpos[idx.qpos_adr], d.qvel[idx.qvel_adr],
                                      q_default=env.q_default, kp=rc.kp, kd=rc.kd,
                                      action_scale=rc.action_scale, torque_limit=idx.torque_limit)
                d = d.replace(ctrl=jnp.zeros_like(d.ctrl).at[idx.actuator_ids].set(tau))
                return mjx.step(env.model, d), None

            d, _ = jax.lax.scan(substep, d, None, length=sub)
            return jnp.concatenate([d.qpos, d.qvel])

        return jax.vmap(one)(qp, qv, ws, a)

    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    n = qpos.shape[0]
    pad = (-n) % batch  # one compiled size
    parts = []
    for b in range(0, n + pad, batch):
        idx_b = np.arange(b, b + batch) % n
        parts.append(np.asarray(step(f32(qpos[idx_b]), f32(qvel[idx_b]), f32(warm[idx_b]),
                                     f32(act[idx_b]))))
    return np.concatenate(parts)[:n]


def contact_classes(model, env, qpos, qvel):
    """Per state: ``flat`` (every touching foot's contacts within 5 deg of vertical), ``edge`` (a
    foot contact more than 30 deg off), and the contacts of each touching foot (C MuJoCo)."""
    import mujoco

    feet, terrain = set(int(g) for g in env.index.foot_geoms), int(env.index.terrain_geom)
    flat, edge, counts = [], [], []
    d = mujoco.MjData(model)
    for s in range(qpos.shape[0]):
        d.qpos[:], d.qvel[:] = qpos[s], qvel[s]
        mujoco.mj_forward(model, d)
        nz = {g: [] for g in feet}
        for j in range(d.ncon):
            c = d.contact[j]
            g = c.geom2 if c.geom1 == terrain else c.geom1
            if g in feet and c.dist < 0:
                nz[g].append(abs(c.frame[2]))
        touching = [v for v in nz.values() if v]
        counts += [len(v) for v in touching]
        flat.append(bool(touching) and all(min(v) > np.cos(np.radians(5)) for v in touching))
        edge.append(any(min(v) < np.cos(np.radians(30)) for v in touching))
    return np.array(flat), np.array(edge), np.array(counts)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run", type=Path, help="a training run directory")
    p.add_argument("--terrain", default="stairs_down")
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--num-robots", type=int, default=4)
    p.add_argument("--duration", type=float, default=10.0, help="s walked to record states")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--record", choices=("native", "player"), default="native",
                   help="the C MuJoCo setting that visits the states (default native)")
    p.add_argument("--variants", nargs="+", default=["native", "player", "iterations50"])
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import mujoco

    from jaxloco import evaluation as ev
    from jaxloco import play
    from jaxloco.config import load_config

    cfg = ev.EvalConfig(terrains=(args.terrain,), levels=(args.level,),
                        num_robots=args.num_robots, duration_s=args.duration, sweep_terrain=None,
                        batch_size=args.num_robots, seed=args.seed)
    env, task = ev.make_eval_env(load_config(args.run).env, cfg)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(args.seed), i))(
        jnp.arange(args.num_robots))
    col = jnp.asarray(task.column)
    state = ev.set_commands(env, jax.jit(jax.vmap(env.reset_at))(keys, col, jnp.zeros_like(col)),
                            jnp.asarray(task.velocity))
    policy, meta = play.load_policy(args.run)
    spec = play.PolicySpec.from_metadata(meta)
    native = play.player_model(env.mj_model, native_ccd=True)
    index = play.world_index(native, spec)
    qpos, qvel, warm, act = record(policy, spec, env.mj_model, np.asarray(state.data.qpos,
                                   np.float64), np.asarray(state.W_command, np.float64),
                                   env.config.max_episode_steps, args.record == "native")
    print(f"{qpos.shape[0]} states ({args.terrain} {args.level}, {args.num_robots} robots, "
          f"recorded with the {args.record} setting)", flush=True)
    flat, edge, counts = contact_classes(native, env, qpos, qvel)
    print(f"C MuJoCo (native CCD): {counts.mean():.2f} contacts per touching foot (max "
          f"{counts.max()}); states with every foot contact within 5 deg of vertical "
          f"{flat.sum()}, with one more than 30 deg off {edge.sum()}", flush=True)
    want = mjx_steps(env, qpos, qvel, warm, act)
    nq = native.nq
    for v in args.variants:
        model = play.player_model(env.mj_model, native_ccd=(v == "native"))
        if v.startswith("iterations"):
            model = copy.deepcopy(model)
            model.opt.iterations = model.opt.ls_iterations = int(v[len("iterations"):])
        elif v not in ("native", "player"):
            raise SystemExit(f"unknown variant {v!r}")
        got = c_steps(model, spec, index, qpos, qvel, warm, act)
        dv = np.linalg.norm(got[:, nq:nq + 3] - want[:, nq:nq + 3], axis=1)
        dw = np.linalg.norm(got[:, nq + 3:nq + 6] - want[:, nq + 3:nq + 6], axis=1)
        for name, sel in (("all", np.ones_like(flat)), ("flat contacts", flat),
                          ("an edge contact", edge)):
            if sel.any():
                print(f"{v:14s} {name:16s} n={sel.sum():5d}  |dv| median {np.median(dv[sel]):.4f} "
                      f"p90 {np.percentile(dv[sel], 90):.4f} m/s   |dw| median "
                      f"{np.median(dw[sel]):.4f} p90 {np.percentile(dw[sel], 90):.3f} rad/s")
    del mujoco
    return 0


if __name__ == "__main__":
    sys.exit(main())
