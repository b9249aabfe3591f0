"""Figures (matplotlib only lives in this package).

Every function takes ``ax=None`` (a new figure when None) and returns the Axes.
"""
