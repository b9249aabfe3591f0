"""How the lammps_*.data/.dump files beside this script were made (LAMMPS 22 Jul 2025).

Run with the PyPI packages ``lammps`` and ``mpich`` (``LD_LIBRARY_PATH`` on the venv's lib):
``python make_lammps.py`` in this folder.  The tests read the files; they need no LAMMPS.
"""

from lammps import lammps


def run(cmds, name):
    l = lammps(cmdargs=["-log", f"{name}.log", "-screen", "none"])
    try:
        l.commands_string(cmds)
    finally:
        l.close()


# 2D: the 3x3 lattice of tests/data/exchange, bonds rows type 1 (K = 1.5), columns type 2 (K = 4)
lines = []
for j in range(3):
    for i in range(3):
        k = 3 * j + i + 1
        lines.append(f"create_atoms 1 single {i + 0.5} {j + 0.5} 0.0")
bonds = []
for j in range(3):
    for i in range(3):
        bonds.append((1, 3 * j + i + 1, 3 * j + (i + 1) % 3 + 1))
for i in range(3):
    for j in range(3):
        bonds.append((2, 3 * j + i + 1, 3 * ((j + 1) % 3) + i + 1))
cb = "\n".join(f"create_bonds single/bond {t} {a} {b} special no" for t, a, b in bonds)
ca = "\n".join(lines)
cmds2 = f"""
units lj
dimension 2
boundary p p p
atom_style hybrid sphere bond
region box block 0 3 0 3 -0.5 0.5
create_box 1 box bond/types 2 extra/bond/per/atom 4
{ca}
set group all diameter 1.0
set atom 5 diameter 1.2
bond_style harmonic
bond_coeff 1 1.5 1.0
bond_coeff 2 4.0 1.0
special_bonds lj/coul 0 1 1
{cb}
special_bonds lj/coul 0 1 1
pair_style zero 1.0
pair_coeff * *
mass 1 1.0
compute b all property/local batom1 batom2
dump d all custom 1 lammps_lattice.dump id type x y z radius
dump l all local 1 lammps_lattice_contacts.dump c_b[1] c_b[2]
run 0
write_data lammps_lattice_hybrid.data
"""
run(cmds2, "l2")

# an empty local dump: no bonds
cmds0 = """
units lj
dimension 2
boundary p p p
atom_style hybrid sphere bond
region box block 0 3 0 3 -0.5 0.5
create_box 1 box bond/types 1 extra/bond/per/atom 4
create_atoms 1 single 0.5 0.5 0.0
create_atoms 1 single 1.5 0.5 0.0
set group all diameter 1.0
bond_style harmonic
bond_coeff 1 1.0 1.0
pair_style zero 1.0
pair_coeff * *
mass 1 1.0
compute b all property/local batom1 batom2
dump d all custom 1 lammps_nobonds.dump id type x y z radius
dump l all local 1 lammps_nobonds_contacts.dump c_b[1] c_b[2]
run 0
"""
run(cmds0, "l0")

# 3D: simple cubic 3x3x3 of spheres r = 0.5 (spacing 1), bonds along the axes, bpm/spring
atoms3 = []
for k in range(3):
    for j in range(3):
        for i in range(3):
            atoms3.append(f"create_atoms 1 single {i + 0.5} {j + 0.5} {k + 0.5}")


def idx(i, j, k):
    return 9 * (k % 3) + 3 * (j % 3) + (i % 3) + 1


b3 = []
for k in range(3):
    for j in range(3):
        for i in range(3):
            for di, dj, dk in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
                b3.append((idx(i, j, k), idx(i + di, j + dj, k + dk)))
cb3 = "\n".join(f"create_bonds single/bond 1 {a} {b} special no" for a, b in b3)
ca3 = "\n".join(atoms3)
cmds3 = f"""
units lj
dimension 3
boundary p p p
atom_style hybrid sphere bond
newton on off
comm_modify vel yes
region box block 0 3 0 3 0 3
create_box 1 box bond/types 1 extra/bond/per/atom 6
{ca3}
set group all diameter 1.0
bond_style bpm/spring
bond_coeff 1 7.0 0.5 0.0
special_bonds lj 0 1 1 coul 1 1 1
{cb3}
pair_style zero 1.0
pair_coeff * *
mass 1 1.0
compute b all property/local batom1 batom2
dump d all custom 1 lammps_cubic.dump id type x y z radius
dump l all local 1 lammps_cubic_contacts.dump c_b[1] c_b[2]
run 0
write_data lammps_cubic.data
"""
run(cmds3, "l3")
