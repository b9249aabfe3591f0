"""Write bpm_rotational.data with granbounds (``python bpm_rotational.py`` in this folder).

The 3x3x3 simple cubic lattice (spacing 1, r = 0.5), each axis its own stiffness: bonds
along x kn = 1e5, kt = 2e4; along y kn = 5e4, kt = 1e4; along z kn = 2e5, kt = 5e4.  The
file has three bond types; ``bpm_rotational.in`` reads it into LAMMPS.
"""

import numpy as np

import granbounds as gb
from granbounds.exchange.lammps import write_data

a = gb.cubic_lattice(3)
axis = np.argmax(np.abs(a.branch_vectors), axis=1)
kn = np.array([1e5, 5e4, 2e5])[axis]
kt = np.array([2e4, 1e4, 5e4])[axis]
write_data(a.with_stiffness(kn=kn, kt=kt), "bpm_rotational.data")
