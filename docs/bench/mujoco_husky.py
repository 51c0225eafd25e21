#!/usr/bin/env python3
"""MuJoCo side-by-side of `husky-sim bench physics` (bare physics rows).

What it models
--------------
N copies of `assets/husky/husky.urdf` on a flat plane, each driven by
constant wheel-speed commands, stepped on one thread at 240 Hz; it reports
physics steps per wall second, Husky-steps per second (N x steps/s, the
figure `husky-sim bench physics` prints as robot-steps/s), the real-time
factor, and CPU seconds of the stepping loop (time.process_time).

The URDF is converted to MJCF here (no xacro, no meshes: the shipped URDF has
primitive collision shapes only, a box chassis and four cylinder wheels;
visual elements are dropped, as rapier also builds from the collision shapes
alone). Per robot:
  - base_link with a free joint, 46 kg, the URDF's inertial origin and
    diagonal inertia; a 0.9874 x 0.5709 x 0.2475 m box;
  - four wheel bodies on hinge joints about y (URDF "continuous", no range),
    2.637 kg, cylinders r = 0.1651 m, width 0.1143 m;
  - one `velocity` actuator per wheel joint: kv = 1000 N m s/rad, force range
    +-100 N m (the rapier model's motor_max_torque_nm), ctrl = wheel speed.
World: plane z = 0, gravity -9.81, timestep 1/240 s, friction 1.0 on the
plane and on every robot geom (MuJoCo combines with max -> 1.0; condim 3,
so torsional/rolling friction are unused). Robots start on a square grid,
random yaw (seed 7), wheels 1 mm above the ground, spaced so that they cannot
reach one another within the simulated time (checked after every run: no
contact between two robots, and the closest pair of chassis centres is
printed). Robot-robot collisions stay enabled, as in rapier
(`robot_collisions = true`), so the broad phase sees every pair.

Wheel command: by default the wheel speeds the rapier bench sets,
`set_command(v = 0.5 m/s, omega = 0.2 rad/s)` through the diff-drive mapping
(R = 0.1651 m, effective track 0.5708 x 1.75): right 3.633 rad/s,
left 2.422 rad/s, so every Husky drives an arc. `--left/--right` override.

Each N: build the model once; per repetition mj_resetData, a warm-up of
`--warmup` simulated seconds (the robots settle onto their wheels and reach
speed; also warms caches), then `--seconds` simulated seconds timed with
time.perf_counter (wall) and time.process_time (CPU), stepping with
mujoco.mj_step(m, d, nstep) so there is no Python in the loop. The figure
is the median of `--reps`. BLAS/OpenMP threads are pinned to 1 (mj_step itself
is single-threaded; no MuJoCo thread pool is created).

What differs from the rapier model (husky-sim world defaults)
-------------------------------------------------------------
  - Solver: MuJoCo defaults, Newton, up to 100 iterations (tolerance 1e-8,
    50 line-search iterations), pyramidal friction cones, soft constraints
    (solref 0.02 s, solimp default), constraint islands on (default), sleep
    off (default). rapier: TGS-soft, 2 substeps x 1 PGS iteration, the
    "simplified" friction model, impulse joints (wheels are joint-
    constrained bodies; MuJoCo uses generalized coordinates, so joints are
    exact and cost nothing in the solver).
  - Integrator: `implicitfast`, not MuJoCo's default `Euler`. This is the one
    non-default setting and it is needed: a "large" kv velocity actuator is
    a damper of 1000 N m s/rad on a wheel of 0.036 kg m^2; the explicit
    Euler step is stable only for kv * dt / I < 2 (kv < ~17 here), while
    implicitfast integrates the actuator's velocity derivative implicitly.
    (rapier's motor is a constraint, motor_factor 1e5, solved with the
    contacts.)
  - Contacts: MuJoCo's cylinder-plane collider (several points per wheel)
    with soft-contact penetration; rapier's cylinder-halfspace manifold.
  - rapier's bench scenario sets linear/angular damping 0.1 1/s on every
    link; MuJoCo has no per-body damping and none is added here (at these
    speeds the effect on cost and motion is negligible).
  - Poses: rapier draws uniform random positions (min separation 1.5 m) in
    a box; here a grid with random yaw. Both spread the robots so they
    never touch.
  - rapier's bench runs 20 s / 10 s / 5 s simulated at 4 / 64 / 256 robots;
    here the same `--seconds` for every N (default 2).

Usage (from the repository root):
  /root/.cache/husky-sim/mujoco-venv/bin/python docs/bench/mujoco_husky.py \
      --robots 4,64,256,1024 --reps 3 --seconds 2
Writes out/bench/mujoco.json (relative to the repository root).
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import platform
import statistics
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parents[2]
DT = 1.0 / 240.0
KV = 1000.0
MAX_TORQUE = 100.0
FRICTION = 1.0
DROP_M = 0.001  # wheels start this far above the ground

# rapier bench command: set_command(0.5, 0.2) through DiffDrive.
_R = 0.1651
_LEFF = 0.5708 * 1.75
RAPIER_RIGHT = (0.5 + 0.5 * _LEFF * 0.2) / _R
RAPIER_LEFT = (0.5 - 0.5 * _LEFF * 0.2) / _R


# --------------------------------------------------------------- URDF -> MJCF
def rpy_to_quat(rpy):
    """URDF rpy (fixed axes X, Y, Z: R = Rz Ry Rx) -> MuJoCo quat (w x y z)."""
    r, p, y = rpy
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _vec(s, default):
    return [float(v) for v in s.split()] if s else list(default)


def _origin(el):
    o = el.find("origin") if el is not None else None
    if o is None:
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    return _vec(o.get("xyz"), [0, 0, 0]), _vec(o.get("rpy"), [0, 0, 0])


def _f(xs):
    return " ".join(f"{x:.9g}" for x in xs)


def parse_urdf(path):
    root = ET.parse(path).getroot()
    links = {l.get("name"): l for l in root.findall("link")}
    joints = root.findall("joint")
    children = {}
    child_names = set()
    for j in joints:
        children.setdefault(j.find("parent").get("link"), []).append(j)
        child_names.add(j.find("child").get("link"))
    roots = [n for n in links if n not in child_names]
    if len(roots) != 1:
        raise SystemExit(f"URDF needs exactly one root link, found {roots}")
    return links, children, roots[0]


def link_xml(link, prefix):
    """Inertial and collision geoms of a URDF link as MJCF elements."""
    out = []
    inn = link.find("inertial")
    if inn is not None:
        xyz, rpy = _origin(inn)
        mass = float(inn.find("mass").get("value"))
        i = inn.find("inertia")
        g = lambda k: float(i.get(k, "0"))
        full = [g("ixx"), g("iyy"), g("izz"), g("ixy"), g("ixz"), g("iyz")]
        if any(abs(x) > 0 for x in full[3:]):
            inertia = f'fullinertia="{_f(full)}"'
        else:
            inertia = f'diaginertia="{_f(full[:3])}"'
        out.append(
            f'<inertial pos="{_f(xyz)}" quat="{_f(rpy_to_quat(rpy))}" '
            f'mass="{mass:.9g}" {inertia}/>'
        )
    for k, col in enumerate(link.findall("collision")):
        xyz, rpy = _origin(col)
        geo = col.find("geometry")
        attrs = f'name="{prefix}{link.get("name")}_c{k}" pos="{_f(xyz)}" quat="{_f(rpy_to_quat(rpy))}"'
        if geo.find("box") is not None:
            size = [0.5 * v for v in _vec(geo.find("box").get("size"), [])]
            out.append(f'<geom type="box" size="{_f(size)}" {attrs}/>')
        elif geo.find("cylinder") is not None:
            c = geo.find("cylinder")
            size = [float(c.get("radius")), 0.5 * float(c.get("length"))]
            out.append(f'<geom type="cylinder" size="{_f(size)}" {attrs}/>')
        elif geo.find("sphere") is not None:
            r = float(geo.find("sphere").get("radius"))
            out.append(f'<geom type="sphere" size="{r:.9g}" {attrs}/>')
        else:
            raise SystemExit(f"unsupported collision geometry in link {link.get('name')}")
    return out


def body_xml(links, children, name, prefix, pos, quat, joint=None):
    lines = [f'<body name="{prefix}{name}" pos="{_f(pos)}" quat="{_f(quat)}">']
    if joint is None:
        lines.append(f'<freejoint name="{prefix}root"/>')
    else:
        jt = joint.get("type")
        axis = _vec(joint.find("axis").get("xyz") if joint.find("axis") is not None else None, [1, 0, 0])
        jname = f'{prefix}{joint.get("name")}'
        if jt == "continuous":
            lines.append(f'<joint name="{jname}" type="hinge" axis="{_f(axis)}"/>')
        elif jt == "revolute":
            lim = joint.find("limit")
            lines.append(
                f'<joint name="{jname}" type="hinge" axis="{_f(axis)}" '
                f'range="{lim.get("lower")} {lim.get("upper")}"/>'
            )
        elif jt == "prismatic":
            lim = joint.find("limit")
            lines.append(
                f'<joint name="{jname}" type="slide" axis="{_f(axis)}" '
                f'range="{lim.get("lower")} {lim.get("upper")}"/>'
            )
        elif jt != "fixed":
            raise SystemExit(f"unsupported joint type {jt}")
    lines += link_xml(links[name], prefix)
    for j in children.get(name, []):
        xyz, rpy = _origin(j)
        lines += body_xml(links, children, j.find("child").get("link"), prefix, xyz, rpy_to_quat(rpy), j)
    lines.append("</body>")
    return lines


def wheel_joints(children):
    out = []
    for js in children.values():
        for j in js:
            if j.get("type") in ("continuous", "revolute"):
                out.append(j.get("name"))
    if len(out) != 4:
        raise SystemExit(f"expected 4 wheel joints, found {out}")
    return out


def scene_xml(urdf, n, spacing, seed):
    links, children, root = parse_urdf(urdf)
    wheels = wheel_joints(children)
    # Height of base_link above the ground when the wheels touch it.
    wheel_j = next(j for js in children.values() for j in js if j.get("name") == wheels[0])
    wz = _origin(wheel_j)[0][2]
    wlink = links[wheel_j.find("child").get("link")]
    radius = float(wlink.find("collision/geometry/cylinder").get("radius"))
    z0 = radius - wz + DROP_M
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n))
    body, act = [], []
    for i in range(n):
        gx, gy = i % side, i // side
        x = (gx - 0.5 * (side - 1)) * spacing
        y = (gy - 0.5 * (side - 1)) * spacing
        yaw = rng.uniform(-math.pi, math.pi)
        p = f"r{i}_"
        body += body_xml(links, children, root, p, [x, y, z0], rpy_to_quat([0, 0, yaw]))
        for w in wheels:
            act.append(
                f'<velocity name="{p}{w}_motor" joint="{p}{w}" kv="{KV:g}" '
                f'forcerange="{-MAX_TORQUE:g} {MAX_TORQUE:g}"/>'
            )
    half = 0.5 * side * spacing + 10.0
    xml = f"""<mujoco model="husky_fleet_{n}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{DT!r}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <size memory="{max(64, 2 * n)}M"/>
  <default><geom friction="{FRICTION:g} 0.005 0.0001" condim="3"/></default>
  <worldbody>
    <geom name="ground" type="plane" size="{half:.6g} {half:.6g} 0.1"/>
    {chr(10).join(body)}
  </worldbody>
  <actuator>
    {chr(10).join(act)}
  </actuator>
</mujoco>"""
    return xml, wheels


# ------------------------------------------------------------------ measuring
def run_checks(m, d, n, base_qadr, start_xy, ground_geom):
    """Distances travelled, uprightness, robot-robot contacts, closest pair."""
    xy = np.array([d.qpos[a : a + 2] for a in base_qadr])
    dist = np.linalg.norm(xy - start_xy, axis=1)
    up = []
    for a in base_qadr:
        w, x, y, z = d.qpos[a + 3 : a + 7]
        up.append(1 - 2 * (x * x + y * y))  # z component of body z axis
    up = np.array(up)
    robot_of_body = {}
    for b in range(1, m.nbody):
        robot_of_body[b] = int(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).split("_")[0][1:])
    cross = 0
    for c in d.contact[: d.ncon] if d.ncon else []:
        if ground_geom in (c.geom1, c.geom2):
            continue
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if robot_of_body[b1] != robot_of_body[b2]:
            cross += 1
    if n > 1:
        diff = xy[:, None, :] - xy[None, :, :]
        dd = np.linalg.norm(diff, axis=2)
        np.fill_diagonal(dd, np.inf)
        closest = float(dd.min())
    else:
        closest = float("inf")
    return dict(
        dist_mean_m=float(dist.mean()),
        dist_min_m=float(dist.min()),
        dist_max_m=float(dist.max()),
        up_z_min=float(up.min()),
        base_z_min_m=float(min(d.qpos[a + 2] for a in base_qadr)),
        base_z_max_m=float(max(d.qpos[a + 2] for a in base_qadr)),
        robot_robot_contacts=cross,
        closest_pair_m=closest,
        ncon=int(d.ncon),
    )


def bench(urdf, n, args):
    t_total = args.warmup + args.seconds
    vmax = max(abs(args.left), abs(args.right)) * _R
    # Bounding radius of a Husky (chassis half diagonal) + the farthest it can
    # travel, twice, plus 1 m.
    spacing = max(args.spacing, 2 * (0.57 + 1.2 * vmax * t_total) + 1.0)
    xml, wheels = scene_xml(urdf, n, spacing, args.seed)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    base_qadr = [
        m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"r{i}_root")] for i in range(n)
    ]
    ctrl = np.array([args.left if "left" in w else args.right for w in wheels])
    if not all(("left" in w) != ("right" in w) for w in wheels):
        raise SystemExit(f"cannot tell left from right in {wheels}")
    warm_steps = round(args.warmup / DT)
    steps = max(1, round(args.seconds / DT))
    walls, cpus, checks = [], [], None
    for rep in range(args.reps):
        mujoco.mj_resetData(m, d)
        d.ctrl[:] = np.tile(ctrl, n)
        mujoco.mj_step(m, d, nstep=warm_steps)
        start_xy = np.array([d.qpos[a : a + 2] for a in base_qadr])
        c0, t0 = time.process_time(), time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        t1, c1 = time.perf_counter(), time.process_time()
        walls.append(t1 - t0)
        cpus.append(c1 - c0)
        ck = run_checks(m, d, n, base_qadr, start_xy, ground)
        if checks is None or ck["robot_robot_contacts"] > checks["robot_robot_contacts"]:
            checks = ck
        checks["warnings"] = int(sum(w.number for w in d.warning))
        print(
            f"  N={n:5d} rep {rep + 1}/{args.reps}: {steps} steps in {walls[-1]:.3f} s wall, "
            f"{cpus[-1]:.3f} s CPU; robot 0 moved {np.linalg.norm(d.qpos[base_qadr[0]:base_qadr[0]+2] - start_xy[0]):.3f} m",
            flush=True,
        )
    # Drive check on robot 0 (last rep): speed and yaw rate over the timed span.
    wall = statistics.median(walls)
    cpu = statistics.median(cpus)
    sps = steps / wall
    return dict(
        robots=n,
        steps=steps,
        simulated_s=steps * DT,
        wall_s=wall,
        wall_s_reps=walls,
        steps_per_s=sps,
        husky_steps_per_s=sps * n,
        real_time_factor=steps * DT / wall,
        cpu_s=cpu,
        cpu_s_reps=cpus,
        husky_steps_per_cpu_s=steps * n / cpu,
        spacing_m=spacing,
        nv=int(m.nv),
        nu=int(m.nu),
        ngeom=int(m.ngeom),
        checks=checks,
    )


def drive_check(urdf, args):
    """One Husky alone: its speed and yaw rate under the command."""
    xml, wheels = scene_xml(urdf, 1, 5.0, args.seed)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    ctrl = np.array([args.left if "left" in w else args.right for w in wheels])
    d.ctrl[:] = ctrl
    mujoco.mj_step(m, d, nstep=round(1.0 / DT))

    def pose():
        w, x, y, z = d.qpos[3:7]
        return d.qpos[:2].copy(), math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    p0, th0 = pose()
    path, yaw_acc, prev_p, prev_th = 0.0, 0.0, p0, th0
    T = 4.0
    for _ in range(round(T / DT)):
        mujoco.mj_step(m, d)
        p, th = pose()
        path += float(np.linalg.norm(p - prev_p))
        yaw_acc += (th - prev_th + math.pi) % (2 * math.pi) - math.pi
        prev_p, prev_th = p, th
    jv = [d.qvel[m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"r0_{w}")]] for w in wheels]
    v_cmd = 0.5 * (args.left + args.right) * _R
    w_cmd = (args.right - args.left) * _R / _LEFF
    return dict(
        seconds=T,
        path_m=path,
        speed_mps=path / T,
        yaw_rate_rps=yaw_acc / T,
        commanded_v_mps=v_cmd,
        commanded_omega_rps_rapier_mapping=w_cmd,
        wheel_speeds_rps=dict(zip(wheels, map(float, jv))),
        wheel_torques_nm=dict(zip(wheels, map(float, d.actuator_force))),
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default="4,64,256,1024")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=2.0, help="timed simulated seconds per rep")
    ap.add_argument("--warmup", type=float, default=0.5, help="untimed simulated seconds per rep")
    ap.add_argument("--left", type=float, default=RAPIER_LEFT, help="left wheel speed, rad/s")
    ap.add_argument("--right", type=float, default=RAPIER_RIGHT, help="right wheel speed, rad/s")
    ap.add_argument("--spacing", type=float, default=0.0, help="grid spacing, m (default: automatic)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--urdf", default=str(REPO / "assets/husky/husky.urdf"))
    ap.add_argument("--out", default=str(REPO / "out/bench/mujoco.json"))
    args = ap.parse_args()
    ns = [int(x) for x in args.robots.split(",") if x]

    print(
        f"MuJoCo {mujoco.__version__} Husky bench: 240 Hz, implicitfast, Newton, one thread; "
        f"wheels left {args.left:.3f} rad/s, right {args.right:.3f} rad/s, kv {KV:g}, |tau| <= {MAX_TORQUE:g} N m"
    )
    dc = drive_check(args.urdf, args)
    print(
        f"drive check (1 Husky, 4 s after 1 s): path {dc['path_m']:.3f} m, speed {dc['speed_mps']:.3f} m/s "
        f"(wheels x R: {dc['commanded_v_mps']:.3f}), yaw rate {dc['yaw_rate_rps']:.3f} rad/s "
        f"(rapier mapping's omega: {dc['commanded_omega_rps_rapier_mapping']:.3f})"
    )
    rows = []
    for n in ns:
        rows.append(bench(args.urdf, n, args))
    print()
    print(f"{'N':>5} {'steps':>6} {'wall s':>8} {'steps/s':>9} {'Husky-steps/s':>14} {'x real time':>11} "
          f"{'CPU s':>8} {'Husky-steps/CPU-s':>18}  travelled mean/min m  closest m  robot-robot contacts  min up_z")
    for r in rows:
        c = r["checks"]
        print(
            f"{r['robots']:>5} {r['steps']:>6} {r['wall_s']:>8.3f} {r['steps_per_s']:>9.1f} "
            f"{r['husky_steps_per_s']:>14.0f} {r['real_time_factor']:>11.2f} {r['cpu_s']:>8.3f} "
            f"{r['husky_steps_per_cpu_s']:>18.0f}  {c['dist_mean_m']:>8.3f} / {c['dist_min_m']:.3f}     "
            f"{c['closest_pair_m']:>7.2f}  {c['robot_robot_contacts']:>20d}  {c['up_z_min']:.4f}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = dict(
        what="MuJoCo Husky fleet, bare physics, constant wheel speeds (docs/bench/mujoco_husky.py)",
        command=" ".join([Path(sys.executable).as_posix(), *sys.argv]),
        mujoco=mujoco.__version__,
        numpy=np.__version__,
        python=platform.python_version(),
        machine=platform.machine(),
        cpu=next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), None)
        if Path("/proc/cpuinfo").exists() else None,
        settings=dict(
            timestep_s=DT, integrator="implicitfast", solver="Newton (default)", iterations=100,
            ls_iterations=50, cone="pyramidal (default)", kv=KV, max_torque_nm=MAX_TORQUE,
            friction=FRICTION, left_rps=args.left, right_rps=args.right,
            warmup_s=args.warmup, seconds=args.seconds, reps=args.reps, seed=args.seed,
        ),
        drive_check=dc,
        rows=rows,
    )
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"results: {out}")


if __name__ == "__main__":
    main()
