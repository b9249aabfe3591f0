"""Slow, loop-based reference implementations for the tests.

Everything here is written independently of ``src/granbounds`` from docs/theory (network.rst
and cell.rst), with explicit Python loops over particles, contacts and faces, so that the
vectorised code can be compared against it.  Only the assembly's raw arrays are used.  Also
the digest of an assembly's arrays that the bit-for-bit generator tests compare.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np


def branch_vectors(assembly):
    """``l_c = x[q] + s_c * box - x[p]``, one contact at a time."""
    out = np.zeros((assembly.n_contacts, 2))
    for c in range(assembly.n_contacts):
        p, q = (int(v) for v in assembly.contacts[c])
        for k in range(2):
            out[c, k] = (
                assembly.x[q, k] + assembly.shift[c, k] * assembly.box[k] - assembly.x[p, k]
            )
    return out


def half_edges(assembly):
    """Half-edges ``(origin, target, vector, contact, forward)``: ``2c`` is p->q, ``2c+1`` q->p."""
    l = branch_vectors(assembly)
    out = []
    for c in range(assembly.n_contacts):
        p, q = (int(v) for v in assembly.contacts[c])
        out.append((p, q, (float(l[c, 0]), float(l[c, 1])), c, True))
        out.append((q, p, (-float(l[c, 0]), -float(l[c, 1])), c, False))
    return out


def face_walks(assembly):
    """Faces of the contact network by walking them one at a time (docs/theory/cell.rst).

    Around each particle the outgoing half-edges are sorted counter-clockwise by angle; the
    half-edge after ``h = u -> v`` (face on the left) is the one leaving ``v`` just clockwise
    of the twin ``v -> u``.

    Returns
    -------
    walks : list of lists of half-edge indices, each in walking order
    face_of : list, the face index of every half-edge
    """
    hes = half_edges(assembly)
    around = {}
    for h, (origin, _, vec, _, _) in enumerate(hes):
        around.setdefault(origin, []).append((math.atan2(vec[1], vec[0]), h))
    position = {}
    for origin in around:
        around[origin].sort()
        for i, (_, h) in enumerate(around[origin]):
            position[h] = (origin, i)

    def twin(h):
        return h + 1 if h % 2 == 0 else h - 1

    def successor(h):
        origin, i = position[twin(h)]
        ring = around[origin]
        return ring[(i - 1) % len(ring)][1]  # just clockwise = previous counter-clockwise

    face_of = [None] * len(hes)
    walks = []
    for start in range(len(hes)):
        if face_of[start] is not None:
            continue
        walk = []
        h = start
        while face_of[h] is None:
            face_of[h] = len(walks)
            walk.append(h)
            h = successor(h)
        if h != start:
            raise AssertionError("the face permutation is not a permutation")
        walks.append(walk)
    return walks, face_of


def face_geometry(assembly, centre_offsets=None):
    """Left/right faces and rotated polygon vectors ``g_c`` from explicit face walks.

    The centre of a face is the mean of the unwrapped origins of its half-edges (plus
    ``centre_offsets[face]`` if given, to test that identities hold for any centre);
    ``a_h = X_face - unwrapped origin of h``; ``g_c = l_c + a(q->p) - a(p->q)``.

    Returns
    -------
    dict with ``walks``, ``face_of``, ``left``, ``right``, ``g``, ``h``, ``centres``
    (unwrapped, relative to the first origin of each walk, plus offsets), ``winding``
    (the sum of the half-edge vectors around each walk).
    """
    hes = half_edges(assembly)
    walks, face_of = face_walks(assembly)
    a = [None] * len(hes)
    centres = []
    winding = []
    for f, walk in enumerate(walks):
        x0 = assembly.x[hes[walk[0]][0]]
        pos = [0.0, 0.0]
        origins = []
        for h in walk:
            origins.append((x0[0] + pos[0], x0[1] + pos[1]))
            pos[0] += hes[h][2][0]
            pos[1] += hes[h][2][1]
        winding.append(tuple(pos))
        cx = sum(o[0] for o in origins) / len(origins)
        cy = sum(o[1] for o in origins) / len(origins)
        if centre_offsets is not None:
            cx += float(centre_offsets[f][0])
            cy += float(centre_offsets[f][1])
        centres.append((cx, cy))
        for h, o in zip(walk, origins, strict=False):
            a[h] = (cx - o[0], cy - o[1])
    m = assembly.n_contacts
    l = branch_vectors(assembly)
    left = np.zeros(m, np.int64)
    right = np.zeros(m, np.int64)
    g = np.zeros((m, 2))
    for c in range(m):
        left[c] = face_of[2 * c]
        right[c] = face_of[2 * c + 1]
        for k in range(2):
            g[c, k] = l[c, k] + a[2 * c + 1][k] - a[2 * c][k]
    h = np.stack([-g[:, 1], g[:, 0]], axis=1)
    return {
        "walks": walks,
        "face_of": face_of,
        "left": left,
        "right": right,
        "g": g,
        "h": h,
        "centres": np.array(centres),
        "winding": np.array(winding),
    }


def same_partition(labels_a, labels_b):
    """True if two labellings of the same items define the same partition."""
    if len(labels_a) != len(labels_b):
        return False
    ab, ba = {}, {}
    for x, y in zip(labels_a, labels_b, strict=False):
        x, y = int(x), int(y)
        if ab.setdefault(x, y) != y or ba.setdefault(y, x) != x:
            return False
    return True


def contact_matrix(n, kn, kt):
    """``kn n n^T + kt t t^T`` for one contact (eq. 5)."""
    t = (-n[1], n[0])
    out = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            out[i, j] = kn * n[i] * n[j] + kt * t[i] * t[j]
    return out


def operator(n_nodes, tail, head, matrices):
    """Dense block Laplacian ``K = D^T M D`` built one edge at a time."""
    K = np.zeros((2 * n_nodes, 2 * n_nodes))
    for c in range(len(tail)):
        a, b = int(tail[c]), int(head[c])
        M = matrices[c]
        for i in range(2):
            for j in range(2):
                K[2 * a + i, 2 * a + j] += M[i, j]
                K[2 * b + i, 2 * b + j] += M[i, j]
                K[2 * a + i, 2 * b + j] -= M[i, j]
                K[2 * b + i, 2 * a + j] -= M[i, j]
    return K


def rhs(n_nodes, tail, head, vectors, matrices, A):
    """``b = -D^T M (A v)`` one edge at a time: ``+M A v`` at the tail, ``-M A v`` at the head."""
    b = np.zeros(2 * n_nodes)
    for c in range(len(tail)):
        y = matrices[c] @ (A @ vectors[c])
        for i in range(2):
            b[2 * int(tail[c]) + i] += y[i]
            b[2 * int(head[c]) + i] -= y[i]
    return b


def local_adjustment(n_nodes, tail, head, vectors, matrices, A):
    """Local adjustment (eqs. 21, 24): each node alone minimises the energy of its edges.

    With the neighbours held at the uniform field, node ``n`` solves the 2x2 system
    ``(sum M_c) w = sum M_c A v_c`` with ``v_c`` pointing away from ``n``; edges from a node
    to itself do not depend on ``w`` and are skipped.  A singular block is solved in the
    least-squares (minimum-norm) sense.
    """
    w = np.zeros((n_nodes, 2))
    for node in range(n_nodes):
        S = np.zeros((2, 2))
        r = np.zeros(2)
        for c in range(len(tail)):
            if tail[c] == head[c]:
                continue
            if tail[c] == node:
                away = vectors[c]
            elif head[c] == node:
                away = -vectors[c]
            else:
                continue
            S += matrices[c]
            r += matrices[c] @ (A @ away)
        if abs(np.linalg.det(S)) > 1e-12 * max(np.trace(S), 1e-300) ** 2:
            w[node] = np.linalg.solve(S, r)
        else:
            w[node] = np.linalg.pinv(S) @ r
    return w


def energy(tail, head, vectors, matrices, A, w):
    """``W = 1/2 sum_c d_c . M_c . d_c`` with ``d_c = A v_c + w[head] - w[tail]``."""
    total = 0.0
    for c in range(len(tail)):
        d = A @ vectors[c] + w[int(head[c])] - w[int(tail[c])]
        total += 0.5 * float(d @ matrices[c] @ d)
    return total


def particle_force_sums(assembly, forces):
    """Net force ``sum_{c: p = tail} f_c - sum_{c: p = head} f_c`` on every particle."""
    out = np.zeros((assembly.n_particles, 2))
    for c in range(assembly.n_contacts):
        p, q = (int(v) for v in assembly.contacts[c])
        out[p] += forces[c]
        out[q] -= forces[c]
    return out


def exact_energy_tensor(n_nodes, tail, head, vectors, matrices, area):
    """4x4 energy tensor of the exact field, by a dense solve with node 0 pinned.

    For each unit loading ``B_i`` the fluctuations minimise the energy (``K w = b``, a dense
    ``numpy.linalg.solve`` on the reference operator); then
    ``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` one edge at a time.
    """
    K = operator(n_nodes, tail, head, matrices)
    values = []
    for i in range(4):
        B = np.zeros(4)
        B[i] = 1.0
        B = B.reshape(2, 2)
        b = rhs(n_nodes, tail, head, vectors, matrices, B)
        w = np.zeros(2 * n_nodes)
        w[2:] = np.linalg.solve(K[2:, 2:], b[2:])
        w = w.reshape(n_nodes, 2)
        d = [B @ vectors[c] + w[int(head[c])] - w[int(tail[c])] for c in range(len(tail))]
        values.append(d)
    T = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            T[i, j] = sum(
                float(values[i][c] @ matrices[c] @ values[j][c]) for c in range(len(tail))
            )
    return T / area


def network_inputs(assembly, dual, normals=None):
    """(n_nodes, tail, head, vectors, matrices) of the particle or polygon network, built
    from the reference face walk and :func:`contact_matrix`."""
    kn = np.broadcast_to(assembly.kn, (assembly.n_contacts,))
    kt = np.broadcast_to(assembly.kt, (assembly.n_contacts,))
    l = branch_vectors(assembly)
    if normals is None:
        normals = [l[c] / math.hypot(l[c, 0], l[c, 1]) for c in range(assembly.n_contacts)]
    if dual:
        geo = face_geometry(assembly)
        mats = np.array(
            [contact_matrix(normals[c], 1 / kn[c], 1 / kt[c]) for c in range(assembly.n_contacts)]
        )
        return len(geo["walks"]), geo["left"], geo["right"], geo["h"], mats
    mats = np.array([contact_matrix(normals[c], kn[c], kt[c]) for c in range(assembly.n_contacts)])
    return assembly.n_particles, assembly.contacts[:, 0], assembly.contacts[:, 1], l, mats


# -- dense stiffness from the energy, contact by contact (2D or 3D, rotation, forces) --------


def cross_matrix(l):
    """``X`` with ``X w = l x w`` (2D: ``w`` about the normal of the plane)."""
    if len(l) == 2:
        return np.array([[l[1]], [-l[0]]])  # l x (w e_z) = w (l_y, -l_x)
    return np.array([[0, -l[2], l[1]], [l[2], 0, -l[0]], [-l[1], l[0], 0]])


def dense_stiffness(a, k_omega=None, prestress=True, vectors=None, volume=None):
    """(d^2, d^2) ``(D - Xi^T H^+ Xi) / V`` built contact by contact from the energy.

    Unknowns ``z = [u_1 (w_1), ..., u_N (w_N), E]``; per contact the relative displacement
    at the contact point, the rotation jump and the centres' relative displacement, with
    the springs, the couple and the geometric stiffness ``-(fn/r)(I - nn)``.  ``vectors``
    (M, d) and ``volume`` replace the assembly's branch vectors and cell measure.
    """
    d, n = a.dim, a.n_particles
    r_ = d * (d - 1) // 2 if k_omega is not None else 0
    b = d + r_
    size = b * n + d * d
    Q = np.zeros((size, size))
    kn, kt = a.contact_stiffness()
    fn = a.fn if (a.fn is not None and prestress) else np.zeros(a.n_contacts)
    for c, (p, q) in enumerate(a.contacts):
        l = (a.branch_vectors if vectors is None else vectors)[c]
        r = np.linalg.norm(l)
        nv = l / r
        P_perp = np.eye(d) - np.outer(nv, nv)
        S = kn[c] * np.outer(nv, nv) + kt[c] * P_perp
        G = -(fn[c] / r) * P_perp
        El = np.zeros((d, d * d))  # E l as a linear map of flattened E
        for i in range(d):
            El[i, i * d : i * d + d] = l
        centre = np.zeros((d, size))
        centre[:, b * q : b * q + d] += np.eye(d)
        centre[:, b * p : b * p + d] -= np.eye(d)
        centre[:, b * n :] = El
        if k_omega is None:
            Q += centre.T @ (S + G) @ centre
            continue
        arm = a.r[p] / (a.r[p] + a.r[q])
        X = cross_matrix(l)
        point = centre.copy()
        point[:, b * p + d : b * p + b] += arm * X
        point[:, b * q + d : b * q + b] += (1 - arm) * X
        jump = np.zeros((r_, size))
        jump[:, b * q + d : b * q + b] += np.eye(r_)
        jump[:, b * p + d : b * p + b] -= np.eye(r_)
        Q += point.T @ S @ point + k_omega * jump.T @ jump + centre.T @ G @ centre
    H, Xi, D = Q[: b * n, : b * n], Q[: b * n, b * n :], Q[b * n :, b * n :]
    V = a.volume if volume is None else volume
    return (D - Xi.T @ np.linalg.pinv(H, rcond=1e-12) @ Xi) / V


def sym_part(C):
    d = int(round(math.sqrt(len(C))))
    T = np.asarray(C).reshape(d, d, d, d)
    S = 0.25 * (T + T.transpose(1, 0, 2, 3) + T.transpose(0, 1, 3, 2) + T.transpose(1, 0, 3, 2))
    return S.reshape(d * d, d * d)


def array_digest(a):
    """SHA-256 of every array of the assembly's file (names, dtypes, shapes and bytes)."""
    h = hashlib.sha256()
    for name, value in sorted(a.to_arrays().items()):
        value = np.ascontiguousarray(value)
        h.update(f"{name} {value.dtype} {value.shape}".encode())
        h.update(value.tobytes())
    return h.hexdigest()
