"""Beeswarm placement: lateral offsets so that markers of equal or close values do not overlap."""

from __future__ import annotations

import numpy as np


def swarm_offsets(values_px: np.ndarray, diameter_px: float) -> np.ndarray:
    """Lateral offsets (px) for markers at heights values_px (px), each as close to the centre line as it can be.

    Markers are placed from the lowest value up; each takes the offset of smallest magnitude at which
    it keeps at least one diameter from every marker already placed.
    """
    values = np.asarray(values_px, dtype=float)
    offsets = np.zeros(len(values))
    placed: list[int] = []
    for i in np.argsort(values, kind="stable"):
        near = [j for j in placed if abs(values[j] - values[i]) < diameter_px]
        # Each near marker forbids an interval of offsets around its own; the best offset is 0 or an interval edge.
        forbidden = []
        for j in near:
            half = np.sqrt(diameter_px**2 - (values[j] - values[i]) ** 2)
            forbidden.append((offsets[j] - half, offsets[j] + half))
        candidates = sorted({0.0, *(edge for interval in forbidden for edge in interval)}, key=lambda c: (abs(c), c))
        for c in candidates:
            if all(not (low + 1e-9 < c < high - 1e-9) for low, high in forbidden):
                offsets[i] = c
                break
        placed.append(int(i))
    return offsets
