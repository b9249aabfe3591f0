"""Where YADE's ScGeom6D puts the contact point of two rotating spheres: ``yade -n -x arms.py``.

Two bonded spheres (R1 = 0.5, R2 = 0.3) across a gap of 0.2 or an overlap of 0.1, both held;
one is given a rotation rate omega about z for one step.  The shear force over
``ks omega dt`` is the kinematic arm (how far from the turning centre the relative
displacement is taken) and the torque on the turning sphere over the shear force its lever
arm (where the force acts).  With ``avoidGranularRatcheting=False`` both are ``R - delta/2``
(delta = R1 + R2 - |l|): one shared point in the middle of the gap or overlap, granbounds'
``contact_point="mid-gap"``.  With YADE's default True the kinematic arm is ``R`` (and the
translation is scaled by (R1 + R2)/|l|, ``ratcheting.py``) while the force still acts at
``R - delta/2``.  Writes arms.txt (YADE 2023.02a).
"""

from yade import O
from yade.minieigenHP import Vector3
from yade.utils import sphere
from yade.wrapper import (
    Bo1_Sphere_Aabb,
    CohFrictMat,
    ForceResetter,
    Ig2_Sphere_Sphere_ScGeom6D,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
    Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
    NewtonIntegrator,
)

R1, R2 = 0.5, 0.3
rows = ["# gap avoidGranularRatcheting turning kinematic_arm torque_arm"]
for gap in (0.2, -0.1):
    for ratcheting in (True, False):
        for who in ("a", "b"):
            O.reset()
            O.periodic = True
            O.cell.setBox(4, 4, 4)
            O.materials.append(
                CohFrictMat(
                    young=1e6,
                    poisson=0.25,
                    frictionAngle=0.5,
                    normalCohesion=1e10,
                    shearCohesion=1e10,
                    isCohesive=True,
                )
            )
            a = O.bodies.append(sphere((1.0, 2.0, 2.0), R1))
            b = O.bodies.append(sphere((1.0 + R1 + R2 + gap, 2.0, 2.0), R2))
            O.engines = [
                ForceResetter(),
                InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=1.5)]),
                InteractionLoop(
                    [
                        Ig2_Sphere_Sphere_ScGeom6D(
                            interactionDetectionFactor=1.5, avoidGranularRatcheting=ratcheting
                        )
                    ],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True)],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()],
                ),
                NewtonIntegrator(damping=0.0),
            ]
            O.dt = 1e-6
            for x in (a, b):
                O.bodies[x].state.blockedDOFs = "xyzXYZ"
            O.step()
            O.bodies[a if who == "a" else b].state.angVel = Vector3(0, 0, 1.0)
            O.step()
            i = O.interactions[a, b]
            arm = i.phys.shearForce.norm() / (i.phys.ks * O.dt)  # |omega x r| / omega
            # the torque on the turning sphere over the shear force: its lever arm
            t = O.forces.t(a if who == "a" else b).norm() / i.phys.shearForce.norm()
            rows.append(f"{gap} {ratcheting} {who} {arm:.9f} {t:.9f}")
open("arms.txt", "w").write("\n".join(rows) + "\n")
