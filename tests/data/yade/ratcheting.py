"""YADE's avoidGranularRatcheting and a bond's shear stiffness: ``yade -n -x ratcheting.py``.

Two bonded spheres (R1 = 0.5, R2 = 0.4) with a gap of 0.2 or an overlap of 0.1, rotations
held, one moved tangentially by delta: the shear force is ks delta (R1 + R2)/|l| with
``Ig2_Sphere_Sphere_ScGeom6D(avoidGranularRatcheting=True)`` (YADE's default) and ks delta
with False.  Writes the ratios to ratcheting.txt (YADE 2023.02a).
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

R1, R2 = 0.5, 0.4
rows = ["# gap avoidGranularRatcheting shear_force/(ks delta) (R1+R2)/|l|"]
for gap in (0.2, -0.1):
    for ratcheting in (True, False):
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
        a = O.bodies.append(sphere((1.0, 2.0, 2.0), R1, fixed=True))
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
        O.bodies[b].state.blockedDOFs = "xyzXYZ"
        O.step()
        O.bodies[b].state.vel = Vector3(0, 1.0, 0)  # delta = 1.0 * dt in one step
        O.step()
        i = O.interactions[a, b]
        length = (O.bodies[b].state.pos - O.bodies[a].state.pos).norm()
        ratio = i.phys.shearForce.norm() / (i.phys.ks * O.dt)
        rows.append(f"{gap} {ratcheting} {ratio:.9f} {(R1 + R2) / length:.9f}")
with open("ratcheting.txt", "w") as f:
    f.write("\n".join(rows) + "\n")
