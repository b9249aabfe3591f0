"""YADE's quasi-static moduli of freely rotating spheres bonded across gaps and overlaps.

Run ``yade -n -x contact_point.py`` (YADE 2023.02a).  64 spheres on a jittered simple cubic
lattice (4 x 4 x 4, spacing 1, centres moved by up to 0.025, radii 0.5 +- 10 %) in a periodic
cell, each bonded to its 6 lattice neighbours whatever the gap (``interactionDetectionFactor``
1.2 finds exactly those: the script checks), so bonds span gaps and overlaps; cohesive linear
springs (``CohFrictMat``, no moment law: free rotation, k_omega = 0) with
``avoidGranularRatcheting=False``, so that the shear spring acts on the relative displacement
at ScGeom's contact point; rest lengths at the initial positions (``phys.unp`` = the initial
penetration, spheres held during the step that creates the bonds: no prestress).  For each
of the six symmetric unit strains a strain of +-1e-5 is imposed through ``O.cell.velGrad``
and the spheres relaxed (damping 0.4) until forces and torques / R balance to 1e-10 of the
mean contact force; ``sigma = (1/V) sum_c f_c l_c^T`` (f on id1 from id2, tension positive,
``l`` from id1 to id2) of the two, over their difference of strain, gives a column of the
6x6 Voigt stiffness.  Writes

* ``contact_point.txt``: the spheres (``textExt``, ``id_x_y_z_r_matId``) and a ``# box:``
  comment;
* ``contact_point_contacts.txt``: ``id1 id2 kn ks`` of every bond;
* ``contact_point_yade.txt``: the Voigt stiffness (rows and columns 11 22 33 23 13 12,
  engineering shear strains), with YADE's version and the convergence reached.
"""

import random

from yade import O, config, export, utils
from yade.minieigenHP import Matrix3, Vector3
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

N, STRAIN, TOL, RAMP, FACTOR = 4, 1e-5, 1e-10, 200, 1.2
rng = random.Random(21)
O.periodic = True
O.cell.setBox(N, N, N)
O.materials.append(
    CohFrictMat(
        young=1e6,
        poisson=0.25,
        frictionAngle=0.5,
        normalCohesion=1e12,
        shearCohesion=1e12,
        isCohesive=True,
        momentRotationLaw=False,
    )
)
site = {}
for i in range(N):
    for j in range(N):
        for k in range(N):
            centre = [c + 0.5 + rng.uniform(-0.025, 0.025) for c in (i, j, k)]
            site[O.bodies.append(sphere(centre, 0.5 * rng.uniform(0.9, 1.1)))] = (i, j, k)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=FACTOR)], verletDist=0),
    InteractionLoop(
        [
            Ig2_Sphere_Sphere_ScGeom6D(
                interactionDetectionFactor=FACTOR, avoidGranularRatcheting=False
            )
        ],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True)],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()],
    ),
    NewtonIntegrator(damping=0.4),
]
O.dt = 0.3 * utils.PWaveTimeStep()
for b in O.bodies:
    b.state.blockedDOFs = "xyzXYZ"  # the step that creates the bonds moves nothing
O.step()
for b in O.bodies:
    b.state.blockedDOFs = ""
    b.state.vel = b.state.angVel = Vector3(0, 0, 0)
bonds = [i for i in O.interactions if i.isReal]
for inter in bonds:  # exactly the lattice neighbours, through the right images
    s, t = site[inter.id1], site[inter.id2]
    diff = [(t[x] - s[x]) % N for x in range(3)]
    assert sorted(diff) in ([0, 0, 1], [0, 0, N - 1]), (s, t)
    inter.phys.unp = inter.geom.penetrationDepth  # rest length: the initial distance
assert len(bonds) == 3 * N**3, len(bonds)
O.step()
assert max(i.phys.normalForce.norm() + i.phys.shearForce.norm() for i in bonds) == 0.0
radius = sum(b.shape.radius for b in O.bodies) / len(O.bodies)
gaps = [i.geom.penetrationDepth / radius for i in bonds]

export.textExt("contact_point.txt", format="id_x_y_z_r_matId")
with open("contact_point.txt", "a") as f:
    f.write("# box: {!r} {!r} {!r}\n".format(*O.cell.size))
with open("contact_point_contacts.txt", "w") as f:
    f.write("# id1 id2 kn ks\n")
    for inter in bonds:
        f.write(f"{inter.id1} {inter.id2} {inter.phys.kn!r} {inter.phys.ks!r}\n")


def stress():
    s = Matrix3.Zero
    for inter in O.interactions:
        if inter.isReal:
            a, b = O.bodies[inter.id1], O.bodies[inter.id2]
            l = b.state.pos + O.cell.hSize * inter.cellDist - a.state.pos
            s += (-(inter.phys.normalForce + inter.phys.shearForce)).outer(l)
    return s / O.cell.volume


def residual():
    """Largest |force| and |torque| / R of a sphere over the mean contact force."""
    mean = sum((i.phys.normalForce + i.phys.shearForce).norm() for i in bonds) / len(bonds)
    worst = max(max(O.forces.f(b.id).norm(), O.forces.t(b.id).norm() / radius) for b in O.bodies)
    return worst / mean


PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
O.saveTmp("reference")
columns, notes = [], []
for a, b in PAIRS:
    sigma, strain = {}, {}
    for sign in (1, -1):
        O.loadTmp("reference")
        bonds = [i for i in O.interactions if i.isReal]
        G = Matrix3.Zero
        G[a, b] += sign * STRAIN / RAMP / O.dt
        if a != b:
            G[b, a] += sign * STRAIN / RAMP / O.dt
            G[a, b] *= 0.5
            G[b, a] *= 0.5
        O.cell.velGrad = G
        O.run(RAMP, True)
        O.cell.velGrad = Matrix3.Zero
        steps, res = 0, 1.0
        while res > TOL and steps < 3_000_000:
            O.run(5000, True)
            steps += 5000
            res = residual()
            if steps % 50000 == 0:
                print(f"  {steps} steps: residual {res:.2e}", flush=True)
        sigma[sign] = stress()
        F = O.cell.trsf
        strain[sign] = F[a, a] - 1.0 if a == b else F[a, b] + F[b, a]  # eps or gamma
        note = f"strain {a + 1}{b + 1} {strain[sign]:+.6e}: {steps} steps, residual {res:.1e}"
        print(note, flush=True)
        notes.append(note)
    ds = (sigma[1] - sigma[-1]) / (strain[1] - strain[-1])
    columns.append([ds[i, j] for i, j in PAIRS])

with open("contact_point_yade.txt", "w") as f:
    f.write(f"# YADE {config.version}, contact_point.py\n")
    f.write(
        f"# {len(O.bodies)} spheres, {len(bonds)} bonds, penetration / mean radius from "
        f"{min(gaps):.3f} to {max(gaps):.3f}\n"
    )
    for line in notes:
        f.write(f"# {line}\n")
    f.write("# Voigt stiffness C_IJ, I, J = 11 22 33 23 13 12: column J is sigma_I per unit\n")
    f.write("# strain J, engineering shear strains (gamma_ab = 2 eps_ab) in columns 4-6\n")
    for i in range(6):
        f.write(" ".join(f"{columns[j][i]!r}" for j in range(6)) + "\n")
