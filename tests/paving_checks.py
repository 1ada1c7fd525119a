"""Shared helpers of the paving tests: a 2-D design box and point-in-boxes membership."""

from __future__ import annotations

import numpy as np

from robustpiezo.paving import Variable


def xy(lo: float = -2.0, hi: float = 2.0, eps: float = 0.05) -> tuple[Variable, Variable]:
    """Design variables x, y in [lo, hi] with resolution eps."""
    return (Variable("x", lo, hi, eps), Variable("y", lo, hi, eps))


def in_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """For each point (m, d): does some box (n, d, 2) contain it (closed boxes)?"""
    hit = np.zeros(len(points), dtype=bool)
    for i in range(0, len(boxes), 512):
        b = boxes[i : i + 512]
        inside = (b[None, :, :, 0] <= points[:, None, :]) & (points[:, None, :] <= b[None, :, :, 1])
        hit |= inside.all(axis=2).any(axis=1)
    return hit
