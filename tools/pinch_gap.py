"""How narrow an object the fingertips can pinch on a table, from the hand model's
geometry alone (robot_model/mjcf.py: fingertip spheres of 8 mm radius at 0.85 of
the 50 mm distal link, distal capsules of the same radius, the 1/3 coupling).

    python tools/pinch_gap.py [--spread RAD] [--tilts DEG,DEG,...]

For a palm tilted by each angle about the object's long axis (0 = parallel to the
table), it searches the inner angles of F1 and F3 (the distal link at 1/3 of
the inner one, as before a breakaway) for the closest the two fingertip spheres
come while both rest on one plane (the table) and no other part of their
fingers is lower than the sphere (a finger past the angle where its distal
link lies flat props itself on the link's body and lifts its tip). It prints
that smallest gap between the sphere surfaces: an object narrower than it
cannot be pinched below its top by fingertips resting on the table. Then, for
the palm parallel to the table, the gap and the tip lift at each inner angle
past that point, and the angle of the contact normal on a cylinder of the
given radius (above horizontal: the tips push it down into the table).

Nothing here reads a trial: it is the hand's kinematics (RESULTS.md, the pen)."""
import argparse
import math
import sys
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim_driver.driver import SimDriver  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--spread", type=float, default=0.0, help="spread angle [rad] (the cup pre-shape: 0.25-0.5)")
ap.add_argument("--tilts", default="-10,0,10", help="palm tilts about the long axis [deg]")
ap.add_argument("--radius", type=float, default=0.0045, help="cylinder radius for the contact angle [m] (pen 4.5 mm)")
a = ap.parse_args()

d = SimDriver(object="pen")
d.configure()
m, data = d.model, d.data
palm = m.site("hand/palm").id
R_TIP = float(m.geom_size[m.geom("hand/F1/tip").id][0])


def qadr(name: str) -> int:
    return int(m.jnt_qposadr[m.joint(name).id])


def finger_points(f: str, inner: float) -> list[np.ndarray]:
    """Sphere centre, then the ends of the finger's capsules, palm frame."""
    data.qpos[qadr(f"hand/{f}/inner")] = inner
    data.qpos[qadr(f"hand/{f}/distal")] = inner / 3
    if f != "F3":
        data.qpos[qadr(f"hand/{f}/spread")] = a.spread
    mujoco.mj_kinematics(m, data)
    R, P = data.site_xmat[palm].reshape(3, 3), data.site_xpos[palm]
    out = [R.T @ (data.geom_xpos[m.geom(f"hand/{f}/tip").id] - P)]
    for g in range(m.ngeom):
        name = m.geom(g).name
        if name.startswith(f"hand/{f}/") and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            ax, h = data.geom_xmat[g].reshape(3, 3)[:, 2], m.geom_size[g][1]
            out += [R.T @ (data.geom_xpos[g] + s * h * ax - P) for s in (-1, 1)]
    return out


def lift(points: list[np.ndarray], n: np.ndarray) -> float:
    """How far the finger's lowest capsule end is below its sphere along n [m] (>0: the tip is lifted)."""
    return max(0.0, max(float(q @ n) for q in points[1:]) - float(points[0] @ n))


angles = np.round(np.arange(1.0, 2.2, 0.005), 3)
F1 = {x: finger_points("F1", x) for x in angles}
F3 = {x: finger_points("F3", x) for x in angles}
print(f"fingertip sphere radius {R_TIP * 1000:.1f} mm, spread {a.spread:.2f} rad")
for deg in (float(x) for x in a.tilts.split(",")):
    b = math.radians(deg)
    n, t = np.array([math.sin(b), 0.0, math.cos(b)]), np.array([math.cos(b), 0.0, -math.sin(b)])
    best = None
    for x1, p1 in F1.items():
        if lift(p1, n) > 1e-4:
            continue
        for x3, p3 in F3.items():
            if lift(p3, n) > 1e-4 or abs(float((p1[0] - p3[0]) @ n)) > 0.0005:
                continue
            gap = abs(float((p1[0] - p3[0]) @ t)) - 2 * R_TIP
            if best is None or gap < best[0]:
                best = (gap, x1, x3)
    if best is None:
        print(f"tilt {deg:+5.1f} deg: no pose with both tips on the table")
    else:
        print(f"tilt {deg:+5.1f} deg: smallest gap with both tips on the table {best[0] * 1000:5.1f} mm "
              f"(inner F1 {best[1]:.2f}, F3 {best[2]:.2f} rad)")
print("palm parallel, both fingers at one inner angle:")
n = np.array([0.0, 0.0, 1.0])
for x in angles[(angles >= 1.75) & (angles <= 2.0)][::10]:
    p1, p3 = F1[x], F3[x]
    gap = abs(float(p1[0][0] - p3[0][0])) - 2 * R_TIP
    up = max(lift(p1, n), lift(p3, n))
    # sphere centre at R_TIP + up over the table; the cylinder's axis at its radius
    s = (R_TIP + up - a.radius) / (R_TIP + a.radius)
    ang = math.degrees(math.asin(max(-1.0, min(1.0, s))))
    print(f"  inner {x:.2f} rad: gap {gap * 1000:5.1f} mm, tip lift {up * 1000:4.1f} mm, "
          f"contact normal on a {a.radius * 2000:.0f} mm cylinder {ang:+5.1f} deg from horizontal")
