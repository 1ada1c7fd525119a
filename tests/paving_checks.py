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


def _canonical(boxes: np.ndarray, *extra: np.ndarray) -> list[np.ndarray]:
    """``boxes`` (and arrays aligned with them) in lexicographic order of the boxes."""
    flat = boxes.reshape(len(boxes), -1)
    order = np.lexsort(flat.T[::-1]) if len(flat) else np.zeros(0, dtype=int)
    return [flat[order]] + [e[order] for e in extra]


def assert_same_paving(a, b) -> None:
    """The two pavings hold the same boxes with the same status (and inside margins);
    the order of the arrays may differ (it depends on the number of worker processes)."""
    for key in ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary"):
        ba, bb = getattr(a, key), getattr(b, key)
        assert (ba is None) == (bb is None), key
        if ba is None:
            continue
        extra = ((a.inside_margin,), (b.inside_margin,)) if key == "inside" else ((), ())
        ca, cb = _canonical(ba, *extra[0]), _canonical(bb, *extra[1])
        assert ca[0].shape == cb[0].shape, (key, ca[0].shape, cb[0].shape)
        for x, y in zip(ca, cb, strict=True):
            assert np.array_equal(x, y), key
    assert a.inside_volume == b.inside_volume and a.boundary_volume == b.boundary_volume
