"""Distances between latitude/longitude/altitude points, for the ground
station scripts beside this file."""

import math


def metres(a, b):
    """Distance between two (lat, lon, alt) points, flat Earth (fine over a few km)."""
    north = (a[0] - b[0]) * 111_132.0
    east = (a[1] - b[1]) * 111_320.0 * math.cos(math.radians(a[0]))
    return math.sqrt(north ** 2 + east ** 2 + (a[2] - b[2]) ** 2)
