"""The synthetic bond-rupture criterion of the paper's Fig. 2A: a corridor around a reference trajectory.

The tip-molecule bond holds at a tip position p (Å, relative to the bonding origin s0) iff

- r <= 3 Å: n·p <= b, a half-space through the line AB (see `Corridor.lower_plane`);
- 3 < r <= 5: d <= R_low;
- 5 < r <= 13.5: d <= R_low + (r - 5);
- 13.5 < r <= 15.5: d <= R_up;
- r > 15.5: d <= R_up + (r - 15.5);

with r = |p| and d the distance from p to the reference polyline. The two narrow bands give the two
heights of raised rupture probability seen in the experiment (paper Fig. 1C and 2B).

A simulated tip (`tip.py`) builds its corridor from its trajectory and strength; the `simulate` job and
the simulated microscope alike ask it. numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.files import read_regular_file, refusal

R_LOW_ANGSTROM = 0.75
R_UP_ANGSTROM = 1.75
PLANE_RADIUS_ANGSTROM = 3.0
LOWER_BAND_END_ANGSTROM = 5.0
UPPER_BAND_START_ANGSTROM = 13.5
UPPER_BAND_END_ANGSTROM = 15.5

# Built-in reference trajectory: lateral distance D from the z axis against z (both Å), in the
# vertical plane x = y, heading into the quadrant x < 0, y < 0.
BUILTIN_KNOTS_Z_D = (
    (0, 0), (1, 0.2), (2, 1.1), (3, 3.3), (4, 5.1), (5, 6.6), (6, 7.5),
    (8, 9.3), (10, 10.8), (12, 12.6), (14, 14.7), (16, 16.5),
)

# Recorded trajectories have tens of thousands of points; simplifying them to this tolerance changes
# every distance d by at most this much, far below the hose radii.
SIMPLIFY_TOLERANCE_ANGSTROM = 0.005


class TrajectoryError(ValueError):
    """A reference trajectory that cannot be used; the message names the file and the problem."""


def builtin_trajectory() -> np.ndarray:
    """The built-in reference trajectory as an (N, 3) array of x, y, z in Å."""
    knots = np.asarray(BUILTIN_KNOTS_Z_D, dtype=float)
    z, lateral = knots[:, 0], knots[:, 1]
    xy = -lateral / np.sqrt(2.0)
    return np.stack([xy, xy, z], axis=1)


MAX_TRAJECTORY_BYTES = 50 * 2**20
"""A recorded trajectory of 10^6 points is about 40 MB of text."""

MAX_COORDINATE_ANGSTROM = 1e6
"""Recorded coordinates may be absolute piezo positions: 100 µm covers the range of any scanner."""

MAX_EXTENT_ANGSTROM = 100.0
"""How far the trajectory may go from its first point: a lift spans tens of Å (success at 14 Å)."""


def load_trajectory(path: str | Path) -> np.ndarray:
    """Read a recorded trajectory (whitespace-separated columns x y z in Å), shifted to start at the origin.

    Checked once, here: a regular file of at most MAX_TRAJECTORY_BYTES of UTF-8 text, three finite
    numbers per line within MAX_COORDINATE_ANGSTROM, at least two points, no point further than
    MAX_EXTENT_ANGSTROM from the first and at least one beyond PLANE_RADIUS_ANGSTROM. Anything else is
    a TrajectoryError naming the file (and the line).
    """
    path = Path(path)
    text = _read_text(path)
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.split("#", 1)[0].strip()
        if not stripped:
            continue
        fields = stripped.split()
        if len(fields) != 3:
            raise TrajectoryError(f"{path}, line {number}: expected 3 columns x y z, found {len(fields)}")
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise TrajectoryError(f"{path}, line {number}: not a number in {stripped[:60]!r}") from None
        if not all(np.isfinite(values)):
            raise TrajectoryError(f"{path}, line {number}: not a finite number in {stripped[:60]!r}")
        if max(abs(v) for v in values) > MAX_COORDINATE_ANGSTROM:
            raise TrajectoryError(f"{path}, line {number}: a coordinate beyond ±{MAX_COORDINATE_ANGSTROM:g} Å "
                                  f"in {stripped[:60]!r}")
        rows.append(values)
    if len(rows) < 2:
        raise TrajectoryError(f"{path}: a trajectory needs at least two points, found {len(rows)}")
    points = np.asarray(rows, dtype=float)
    points -= points[0]
    distance = np.linalg.norm(points, axis=1)
    if distance.max() > MAX_EXTENT_ANGSTROM:
        far = int(np.argmax(distance > MAX_EXTENT_ANGSTROM))
        raise TrajectoryError(f"{path}: point {far + 1} is {distance[far]:.3g} Å from the first point; "
                              f"a lift spans at most {MAX_EXTENT_ANGSTROM:g} Å")
    if distance.max() <= PLANE_RADIUS_ANGSTROM:
        raise TrajectoryError(
            f"{path}: the trajectory never gets {PLANE_RADIUS_ANGSTROM:g} Å away from its first point"
        )
    return points


def _read_text(path: Path) -> str:
    try:
        data = read_regular_file(path, follow_links=True, max_bytes=MAX_TRAJECTORY_BYTES)
    except OSError as exc:
        raise TrajectoryError(refusal(exc, path, "trajectory file", "give a text file of x y z columns")) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise TrajectoryError(f"{path}: not a text file (not UTF-8)") from None


def simplify_polyline(points: np.ndarray, tolerance: float = SIMPLIFY_TOLERANCE_ANGSTROM) -> np.ndarray:
    """Ramer-Douglas-Peucker: drop points that lie within `tolerance` of the simplified polyline."""
    keep = np.zeros(len(points), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        first, last = stack.pop()
        if last - first < 2:
            continue
        inner = points[first + 1 : last]
        distance = _distance_to_segment(inner, points[first], points[last])
        worst = int(np.argmax(distance))
        if distance[worst] > tolerance:
            split = first + 1 + worst
            keep[split] = True
            stack.append((first, split))
            stack.append((split, last))
    return points[keep]


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    length2 = float(ab @ ab)
    t = np.zeros(len(p)) if length2 == 0.0 else np.clip((p - a) @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def distance_to_polyline(positions: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance (Å) from each of (N, 3) positions to an (M, 3) polyline; vectorised over both."""
    a = polyline[:-1]  # (S, 3)
    ab = polyline[1:] - a
    length2 = np.einsum("sk,sk->s", ab, ab)
    length2 = np.where(length2 == 0.0, 1.0, length2)
    ap = positions[:, None, :] - a[None, :, :]  # (N, S, 3)
    t = np.clip(np.einsum("nsk,sk->ns", ap, ab) / length2, 0.0, 1.0)
    closest = ap - t[..., None] * ab[None]
    return np.sqrt(np.einsum("nsk,nsk->ns", closest, closest).min(axis=1))


def first_point_at_radius(polyline: np.ndarray, radius: float) -> np.ndarray:
    """The first point along the polyline at distance `radius` from the origin."""
    r = np.linalg.norm(polyline, axis=1)
    beyond = np.nonzero(r >= radius)[0]
    if len(beyond) == 0:
        raise TrajectoryError(f"the trajectory never reaches {radius:g} Å from its first point")
    j = int(beyond[0])
    if j == 0:
        return polyline[0]
    p, q = polyline[j - 1], polyline[j]
    # Solve |p + t (q - p)| = radius for t in [0, 1].
    d = q - p
    qa, qb, qc = d @ d, 2 * p @ d, p @ p - radius**2
    t = (-qb + np.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
    return p + np.clip(t, 0.0, 1.0) * d


@dataclass(frozen=True)
class Corridor:
    """The rupture criterion around one reference polyline, for one tip strength."""

    polyline: np.ndarray
    tip_strength: float = 1.0
    r_low: float = field(init=False)
    r_up: float = field(init=False)
    plane_normal: np.ndarray = field(init=False)
    plane_offset: float = field(init=False)

    def __post_init__(self) -> None:
        if not self.tip_strength > 0:
            raise ValueError(f"tip strength must be positive, got {self.tip_strength}")
        polyline = simplify_polyline(np.asarray(self.polyline, dtype=float))
        object.__setattr__(self, "polyline", polyline)
        object.__setattr__(self, "r_low", R_LOW_ANGSTROM * self.tip_strength)
        object.__setattr__(self, "r_up", R_UP_ANGSTROM * self.tip_strength)
        normal, offset = self.lower_plane()
        object.__setattr__(self, "plane_normal", normal)
        object.__setattr__(self, "plane_offset", offset)

    @classmethod
    def builtin(cls, tip_strength: float = 1.0) -> "Corridor":
        return cls(builtin_trajectory(), tip_strength)

    def lower_plane(self) -> tuple[np.ndarray, float]:
        """n and b of the half-space n·p <= b that decides rupture within 3 Å of the origin.

        A is the first trajectory point 3 Å from the origin, raised in z by 1.5 R_low; B is 3 Å from the
        origin at z = 0, laterally opposite to A; P is the point of line AB nearest the origin.
        """
        a = first_point_at_radius(self.polyline, PLANE_RADIUS_ANGSTROM).copy()
        lateral = a[:2]
        if np.linalg.norm(lateral) == 0.0:
            raise TrajectoryError("the trajectory leaves the origin straight along z; its lateral direction is undefined")
        a[2] += 1.5 * self.r_low
        b = np.zeros(3)
        b[:2] = -PLANE_RADIUS_ANGSTROM * lateral / np.linalg.norm(lateral)
        direction = (b - a) / np.linalg.norm(b - a)
        p = a - (a @ direction) * direction
        offset = float(np.linalg.norm(p))
        return p / offset, offset

    def allowed_distance(self, r: np.ndarray) -> np.ndarray:
        """The corridor radius (Å) at distance r from the origin, for r > 3 Å."""
        return np.select(
            [r <= LOWER_BAND_END_ANGSTROM, r <= UPPER_BAND_START_ANGSTROM, r <= UPPER_BAND_END_ANGSTROM],
            [np.full_like(r, self.r_low), self.r_low + (r - LOWER_BAND_END_ANGSTROM), np.full_like(r, self.r_up)],
            self.r_up + (r - UPPER_BAND_END_ANGSTROM),
        )

    def bond_holds(self, positions_angstrom: np.ndarray) -> np.ndarray:
        """For a batch of tip positions (..., 3) in Å: True where the tip-molecule bond holds."""
        p = np.asarray(positions_angstrom, dtype=float)
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        r = np.linalg.norm(p, axis=1)
        near = r <= PLANE_RADIUS_ANGSTROM
        holds = np.empty(len(p), dtype=bool)
        # n·p written out, not as a matrix product: BLAS may round a row's product differently with other
        # rows beside it, and whether one run's bond holds must not depend on the other runs of its batch.
        q, n = p[near], self.plane_normal
        holds[near] = (q[:, 0] * n[0] + q[:, 1] * n[1]) + q[:, 2] * n[2] <= self.plane_offset
        far = ~near
        if far.any():
            holds[far] = distance_to_polyline(p[far], self.polyline) <= self.allowed_distance(r[far])
        return holds.reshape(shape)


def rotate_about_z(points: np.ndarray, degrees: float) -> np.ndarray:
    """The polyline turned about the z axis, for tips whose preferred direction differs."""
    angle = np.deg2rad(degrees)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return points @ rotation.T
