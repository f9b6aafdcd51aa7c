#!/usr/bin/env python3
"""MuJoCo anchor for `physics_step step/1x4`: CPU cost of one simulated second.

The scene is built from OUR FR3 description (space-sim/robots/fr3.urdf),
compiled by MuJoCo's own URDF importer, then edited with MjSpec to match the
rapier true plant of space-sim/benches/physics_step.rs:

* the two prismatic finger joints are removed (in the rapier plant the
  fingers are collision shapes carried by link 7, not degrees of freedom), so
  the arm has 7 DoFs; the finger bodies become static and are fused into
  link 7 (same mass distribution as the rapier plant's last body);
* joint damping 0.02 N m s/rad, frictionloss 0.2 N m (HardwareUnit::fr3_unit_1,
  replacing the URDF's <dynamics>), armature 0.195 (joints 1-4) / 0.074
  (joints 5-7) kg m^2 (RapierPlantConfig's FR3 default, = Menagerie);
* a fixed table box 1.4 x 1.2 x 0.05 m with its top at z = 0, centred at
  (0.4, 0) (TableConfig::default), friction 1;
* one free 5 cm, 0.1 kg box resting on the table at (0.5, 0), friction 1;
* contact filtering as in the rapier plant: no arm self-contacts, link 1
  (which sits in the mount, below the table top) kept off the table, every
  arm geom collides with the box and the table;
* no floor (the rapier scene has none); timestep 1 ms, MuJoCo's default
  solver (Newton, pyramidal cones, Euler integrator, 100 iterations max);
* a constant joint torque equal to qfrc_bias at the home pose with zero
  velocity (MuJoCo's own gravity compensation), applied through
  qfrc_applied; 200 settling steps, then 1000 steps timed, median of 5.

The timed call is `mj_step(m, d, nstep=1000)` (the loop in C, no Python per
step); the Python-loop figure (1000 separate `mj_step` calls) is printed too,
and, as diagnostics, the CPU time of the same model with contacts disabled
and with all constraints (contacts, joint friction, limits) disabled.
Prints one JSON object on stdout.
"""

import argparse
import json
import math
import os
import statistics
import sys
import time

import mujoco

HOME = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
ARMATURE = [0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074]
DAMPING = 0.02  # HardwareUnit::fr3_unit_1 viscous_friction
FRICTIONLOSS = 0.2  # HardwareUnit::fr3_unit_1 coulomb_friction

# contype / conaffinity bits (MuJoCo collides a pair when either geom's
# contype meets the other's conaffinity)
ARM, TABLE, OBJECT, MOUNT = 1, 2, 4, 8


def build(urdf_path):
    with open(urdf_path) as f:
        spec = mujoco.MjSpec.from_string(f.read())
    spec.option.timestep = 0.001
    # The importer turns the second finger's <mimic> into a joint equality.
    for e in list(spec.equalities):
        spec.delete(e)
    for j in list(spec.joints):
        if j.name.startswith("fr3_finger_joint"):
            spec.delete(j)
    arm = [spec.joint(f"fr3_joint{i}") for i in range(1, 8)]
    for j, a in zip(arm, ARMATURE):
        j.armature = a
        j.frictionloss = FRICTIONLOSS
        d = list(j.damping) if hasattr(j.damping, "__len__") else None
        if d is not None:
            d = [0.0] * len(d)
            d[0] = DAMPING
            j.damping = d
        else:
            j.damping = DAMPING
    for b in spec.bodies:
        for g in b.geoms:
            g.friction = [1.0, 0.005, 0.0001]
            if b.name in ("world", "base", "fr3_link0", "fr3_link1"):
                # rapier's G_MOUNT: collides with the box only
                g.contype, g.conaffinity = MOUNT, OBJECT
            else:
                g.contype, g.conaffinity = ARM, TABLE | OBJECT
    world = spec.worldbody
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.7, 0.6, 0.025],
        pos=[0.4, 0.0, -0.025],
        friction=[1.0, 0.005, 0.0001],
        contype=TABLE,
        conaffinity=ARM | OBJECT,
    )
    box = world.add_body(name="box", pos=[0.5, 0.0, 0.025])
    box.add_freejoint()
    box.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.025, 0.025, 0.025],
        mass=0.1,
        friction=[1.0, 0.005, 0.0001],
        contype=OBJECT,
        conaffinity=ARM | TABLE | OBJECT,
    )
    model = spec.compile()
    return model


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--urdf", default="space-sim/robots/fr3.urdf")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    m = build(args.urdf)
    d = mujoco.MjData(m)
    arm_qadr = [m.jnt_qposadr[m.joint(f"fr3_joint{i}").id] for i in range(1, 8)]
    arm_dadr = [m.jnt_dofadr[m.joint(f"fr3_joint{i}").id] for i in range(1, 8)]
    for a, q in zip(arm_qadr, HOME):
        d.qpos[a] = q
    mujoco.mj_forward(m, d)
    tau = d.qfrc_bias.copy()
    d.qfrc_applied[:] = 0.0
    for a in arm_dadr:
        d.qfrc_applied[a] = tau[a]

    mujoco.mj_step(m, d, nstep=200)  # let the box settle

    def timed(fn):
        wall, cpu = [], []
        for _ in range(args.repeats):
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            wall.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.thread_time() - c0) * 1e3)
        return wall, cpu

    wall, cpu = timed(lambda: mujoco.mj_step(m, d, nstep=1000))

    def py_loop():
        for _ in range(1000):
            mujoco.mj_step(m, d)

    wall_py, _ = timed(py_loop)

    # Diagnostics: the same model with contacts, then all constraints
    # (contacts, joint friction, limits) switched off, fresh data each.
    def variant(flag):
        mv = build(args.urdf)
        mv.opt.disableflags |= flag
        dv = mujoco.MjData(mv)
        for a, q in zip(arm_qadr, HOME):
            dv.qpos[a] = q
        dv.qfrc_applied[:] = d.qfrc_applied
        mujoco.mj_step(mv, dv, nstep=200)
        w, c = timed(lambda: mujoco.mj_step(mv, dv, nstep=1000))
        return statistics.median(c)

    no_contact = variant(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    no_constraint = variant(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)

    box_id = m.body("box").id
    q_err = max(abs(d.qpos[a] - q) for a, q in zip(arm_qadr, HOME))
    out = {
        "mujoco_version": mujoco.__version__,
        "ms_per_sim_second_wall_median": statistics.median(wall),
        "ms_per_sim_second_wall_min": min(wall),
        "ms_per_sim_second_cpu_median": statistics.median(cpu),
        "ms_per_sim_second_python_loop_median": statistics.median(wall_py),
        "diag_cpu_ms_contacts_disabled": no_contact,
        "diag_cpu_ms_constraints_disabled": no_constraint,
        "repeats": args.repeats,
        "nbody": m.nbody,
        "njnt": m.njnt,
        "nv": m.nv,
        "ngeom": m.ngeom,
        "ncon": int(d.ncon),
        "box_z": float(d.xpos[box_id][2]),
        "arm_max_abs_q_drift_rad": float(q_err),
        "solver": mujoco.mjtSolver(m.opt.solver).name,
        "cone": mujoco.mjtCone(m.opt.cone).name,
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
        "timestep": m.opt.timestep,
        "threads": os.environ.get("OMP_NUM_THREADS", "mujoco default (single)"),
    }
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
