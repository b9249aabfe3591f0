"""Periodic rectangular cell: all image arithmetic lives here.

A contact joins particle ``p`` to the image of particle ``q`` displaced by ``shift * box``;
nothing is ever guessed by minimum image, except in statistics over pairs of points
(:func:`minimum_image`), where it is what is meant.
"""

import numpy as np


def branch_vectors(x, box, contacts, shift):
    """Branch vectors ``l_c = x[q] + s_c * box - x[p]`` (section 2 of the paper).

    Parameters
    ----------
    x : (N, 2) float array
        Particle centres.
    box : (2,) float array
        Cell side lengths ``(Lx, Ly)``.
    contacts : (M, 2) int array
        Particle indices ``(p, q)`` of each contact.
    shift : (M, 2) int array
        Image shift of ``q`` seen from ``p``.

    Returns
    -------
    (M, 2) float array
    """
    return x[contacts[:, 1]] + shift * box - x[contacts[:, 0]]


def wrap(x, box):
    """Positions brought into ``[0, Lx) x [0, Ly)`` and the integer images removed.

    Returns
    -------
    wrapped : (N, 2) float array
    image : (N, 2) int array
        ``x = wrapped + image * box``.
    """
    image = np.floor(x / box).astype(np.int64)
    wrapped = x - image * box
    # floor can leave a value equal to L by round-off
    over = wrapped >= box
    wrapped = np.where(over, wrapped - box, wrapped)
    image = image + over
    return wrapped, image


def minimum_image(d, box):
    """Separation vectors brought to their nearest periodic image."""
    return d - box * np.round(d / box)


def rot90(v):
    """Counter-clockwise rotation by 90 degrees of the last axis: ``(a, b) -> (-b, a)``."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)
