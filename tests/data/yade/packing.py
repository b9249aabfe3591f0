"""A small bonded packing written by YADE itself (2023.02a): ``yade -n -x packing.py``.

27 spheres on a jittered simple cubic lattice (spacing 1, radii 0.5 +- 10 %) in a periodic
cell, every pair closer than 1.2 (R1 + R2) bonded (gaps and overlaps), one step of a
cohesive contact law so that YADE sets kn, ks and the normal forces.  Writes

* ``packing.txt``: the spheres, ``textExt(FILE, format="id_x_y_z_r_matId")`` (YADE 2023.02a
  refuses ``format="id_x_y_z_r"``), with the cell appended as a ``# box:`` comment;
* ``packing_contacts.txt``: one interaction per line, ``id1 id2 kn ks fn``, fn the normal
  force along the normal (> 0 in compression).

Read with ``granbounds analyze packing.txt`` (the cell from the comment; without it,
``--box`` with the three lengths of ``O.cell.size``).
"""

import random

from yade import O, export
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

rng = random.Random(7)  # sphere() draws colours from the module random
O.periodic = True
O.cell.setBox(3, 3, 3)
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
for i in range(3):
    for j in range(3):
        for k in range(3):
            centre = [c + 0.5 + rng.uniform(-0.05, 0.05) for c in (i, j, k)]
            O.bodies.append(sphere(centre, 0.5 * rng.uniform(0.9, 1.1)))
factor = 1.2
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=factor)], verletDist=0),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D(interactionDetectionFactor=factor)],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True)],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()],
    ),
    NewtonIntegrator(damping=0.0),
]
O.dt = 1e-7
O.step()

export.textExt("packing.txt", format="id_x_y_z_r_matId")
with open("packing.txt", "a") as f:
    f.write("# box: {!r} {!r} {!r}\n".format(*O.cell.size))  # the --box: O.cell.size
with open("packing_contacts.txt", "w") as f:
    f.write("# id1 id2 kn ks fn\n")
    for i in O.interactions:
        if i.isReal:
            fn = i.phys.normalForce.dot(i.geom.normal)
            f.write(f"{i.id1} {i.id2} {i.phys.kn!r} {i.phys.ks!r} {fn!r}\n")
