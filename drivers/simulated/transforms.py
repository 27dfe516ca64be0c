"""Transforms of a reference trajectory: what makes one tip's preferred lifting path differ from another's.

Pure functions on (N, 3) polylines in Å from the bonding origin (x, y, z), numpy only. A simulated tip
(`tip.py`) records its transform values and applies them, with `transform_trajectory`, to its reference
trajectory before it builds its corridor, always in this order:

1. **steepness S**: lateral distances from the z axis scaled by S (S > 1 leans the path more);
2. **bend DEG**: the heading turns with height, linearly in z, by nothing below z = 3 Å and by DEG in all
   from z = 14 Å on (`BEND_START_Z_ANGSTROM`, `BEND_END_Z_ANGSTROM`);
3. **mirror**: reflected in the plane x = 0 (x becomes -x), so a path that leans one way leans the other;
4. **turn DEG**: turned about the z axis.

Steepness first, so that it scales the path the tip was given, not a bent one; bend before mirror and turn,
so that "bent by +90°" turns the heading the same way (anticlockwise seen from above) for every tip before
the tip's mirror and turn place it. The part of the path below 3 Å is never bent: the corridor's plane
rule (r <= 3 Å) is derived from the first point 3 Å from the origin, which lies below z = 3 Å, so a bend
leaves it as the turn and mirror move it, rigidly. Default values change nothing, bit for bit: a transform
at its identity is not applied at all.
"""

from __future__ import annotations

import numpy as np

BEND_START_Z_ANGSTROM = 3.0
"""Below this height a bend leaves the path alone (the plane rule's part of the corridor)."""
BEND_END_Z_ANGSTROM = 14.0
"""From this height (the success height) on, the heading is turned by the full bend."""
BEND_MAX_Z_STEP_ANGSTROM = 0.1
"""A bent polyline has a point at least this often in z between the two heights, so that it bends smoothly."""


def turn(points: np.ndarray, degrees: float) -> np.ndarray:
    """The polyline turned about the z axis by `degrees` (anticlockwise seen from above)."""
    angle = np.deg2rad(degrees)
    c, s = np.cos(angle), np.sin(angle)
    p = np.asarray(points, dtype=float)
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], p[:, 2]], axis=1)


def mirror(points: np.ndarray) -> np.ndarray:
    """The polyline reflected in the plane x = 0: x becomes -x."""
    p = np.array(points, dtype=float)
    p[:, 0] = -p[:, 0]
    return p


def scale_lateral(points: np.ndarray, steepness: float) -> np.ndarray:
    """The polyline with every point's lateral distance from the z axis scaled by `steepness`; z unchanged."""
    p = np.array(points, dtype=float)
    p[:, :2] *= steepness
    return p


def bend_angle(z_angstrom: np.ndarray, degrees: float) -> np.ndarray:
    """How far a bend of `degrees` turns the heading at heights z: 0 below 3 Å, all of it from 14 Å, linear between."""
    fraction = (np.asarray(z_angstrom, dtype=float) - BEND_START_Z_ANGSTROM) / (BEND_END_Z_ANGSTROM - BEND_START_Z_ANGSTROM)
    return degrees * np.clip(fraction, 0.0, 1.0)


def bend(points: np.ndarray, degrees: float) -> np.ndarray:
    """The polyline whose heading turns with height by `degrees` in all between z = 3 Å and 14 Å.

    Each point is turned about the z axis by `bend_angle` of its own height. Segments that cross the
    bending heights are first divided (points at most BEND_MAX_Z_STEP_ANGSTROM apart in z, and one at
    each of the two heights), so that the bent path follows the bend rather than cutting its chords.
    """
    p = _densified(np.asarray(points, dtype=float))
    angle = np.deg2rad(bend_angle(p[:, 2], degrees))
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], p[:, 2]], axis=1)


def _densified(points: np.ndarray) -> np.ndarray:
    pieces = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        low, high = sorted((a[2], b[2]))
        inside = max(0.0, min(high, BEND_END_Z_ANGSTROM) - max(low, BEND_START_Z_ANGSTROM))
        cuts = [t for t in ((h - a[2]) / (b[2] - a[2]) for h in (BEND_START_Z_ANGSTROM, BEND_END_Z_ANGSTROM)
                            if low < h < high)] if b[2] != a[2] else []
        count = int(np.ceil(abs(b[2] - a[2]) / BEND_MAX_Z_STEP_ANGSTROM)) if inside > 0 else 0
        ts = sorted(set(cuts) | {i / count for i in range(1, count)} | {1.0}) if count else sorted(set(cuts) | {1.0})
        pieces.append(a + np.asarray(ts)[:, None] * (b - a))
    return np.concatenate(pieces)


def transform_trajectory(points: np.ndarray, turn_degrees: float = 0.0, mirrored: bool = False,
                         bend_degrees: float = 0.0, steepness: float = 1.0) -> np.ndarray:
    """The reference trajectory transformed in the module's order: steepness, bend, mirror, turn.

    A transform at its identity (0°, not mirrored, 0°, 1) is skipped, so the defaults return `points` itself.
    """
    if steepness != 1.0:
        points = scale_lateral(points, steepness)
    if bend_degrees != 0.0:
        points = bend(points, bend_degrees)
    if mirrored:
        points = mirror(points)
    if turn_degrees != 0.0:
        points = turn(points, turn_degrees)
    return points
