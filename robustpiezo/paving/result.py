"""The result of a paving: boxes by status, volumes, queries, JSON/NPZ export and the plot."""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from ..files import save_figure, write_bytes, write_stream
from .problem import BOUNDARY, INSIDE, OUTSIDE, Variable

__all__ = ["Paving"]

_EMPTY = np.zeros((0, 0, 2))


@dataclass
class Paving:
    """The result of :func:`pave`: boxes by status, volumes, nominal set, provenance.

    Box arrays have shape ``(n, d, 2)``: ``boxes[i, j] = [lo, hi]`` of variable ``j`` in
    SI units. Volumes are products of the continuous variables' widths (SI units, e.g.
    m^2 for two lengths), summed over the discrete choices. ``nominal_inside`` and
    ``nominal_boundary`` pave the same query with every uncertain parameter at its
    nominal value (designs in ``nominal_inside`` but not in ``inside`` work only for
    lucky parts). ``complete`` is False after an early stop (the unfinished boxes are
    in ``boundary``); ``stop_reason`` says why.
    """

    variables: tuple[Variable, ...]
    constraints: tuple[str, ...]
    inside: np.ndarray
    boundary: np.ndarray
    outside: np.ndarray
    inside_margin: np.ndarray
    nominal_inside: np.ndarray | None = None
    nominal_boundary: np.ndarray | None = None
    complete: bool = True
    stop_reason: str = "resolution eps reached"
    levels: int = 0
    evaluations: int = 0
    elapsed: float = 0.0
    uncertain: tuple[str, ...] = ()
    name: str = "design query"
    #: ``(wall s, CPU s)`` of each sub-paving task where it ran (robust paving first,
    #: then nominal); empty when no frontier was split. Not part of the JSON.
    task_times: tuple[tuple[float, float], ...] = ()

    # -- volumes --------------------------------------------------------------
    def _cont(self) -> list[int]:
        return [i for i, v in enumerate(self.variables) if not v.discrete]

    def volume(self, boxes: np.ndarray | None) -> float:
        if boxes is None or boxes.shape[0] == 0:
            return 0.0
        w = boxes[:, self._cont(), 1] - boxes[:, self._cont(), 0]
        # fsum: correctly rounded, so the volume does not depend on the order of the
        # boxes (which depends on the number of worker processes)
        return math.fsum(np.prod(w, axis=1))

    @property
    def inside_volume(self) -> float:
        return self.volume(self.inside)

    @property
    def boundary_volume(self) -> float:
        return self.volume(self.boundary)

    @property
    def outside_volume(self) -> float:
        return self.volume(self.outside)

    @property
    def nominal_inside_volume(self) -> float:
        return self.volume(self.nominal_inside)

    @property
    def nominal_boundary_volume(self) -> float:
        return self.volume(self.nominal_boundary)

    @property
    def total_volume(self) -> float:
        return self.inside_volume + self.boundary_volume + self.outside_volume

    @property
    def counts(self) -> dict[str, int]:
        return {"inside": len(self.inside), "boundary": len(self.boundary), "outside": len(self.outside)}

    # -- queries --------------------------------------------------------------
    def best_inside_box(self) -> dict[str, tuple[float, float]] | None:
        """The inside box with the largest guaranteed margin (ties: the largest box, then
        the lowest corner, so the pick does not depend on the order of the boxes).

        The margin of a box is the smallest, over the constraints, of the guaranteed
        slack ``(g_min - lo)/scale`` or ``(hi - g_max)/scale`` (``scale`` = the size of the
        constraint's threshold), so 0.1 means every constraint holds with 10 % to spare
        over the whole box and the whole uncertain box. None when no box is inside.
        """
        if len(self.inside) == 0:
            return None
        vol = np.prod(self.inside[:, self._cont(), 1] - self.inside[:, self._cont(), 0], axis=1)
        corner = self.inside[:, ::-1, 0].T  # lexsort: the last key is the primary one
        order = np.lexsort((*corner, -vol, -self.inside_margin))
        b = self.inside[order[0]]
        return {v.name: (float(b[i, 0]), float(b[i, 1])) for i, v in enumerate(self.variables)}

    def contains_status(self, x: Mapping[str, float]) -> int:
        """INSIDE / OUTSIDE / BOUNDARY of a point (first box found; boundary wins ties)."""
        pt = np.array([float(x[v.name]) for v in self.variables])
        for arr, st in ((self.boundary, BOUNDARY), (self.inside, INSIDE), (self.outside, OUTSIDE)):
            if len(arr) and np.any(np.all((arr[:, :, 0] <= pt) & (pt <= arr[:, :, 1]), axis=1)):
                return st
        raise ValueError(f"point {dict(x)} lies outside the design box")

    def summary(self) -> dict[str, Any]:
        """Plain-data summary (volumes in SI, counts, provenance)."""
        s = {
            "name": self.name,
            "variables": [
                {
                    "name": v.name,
                    "unit": v.unit,
                    "lo": v.lo,
                    "hi": v.hi,
                    "eps": v.eps if not v.discrete else None,
                    "choices": list(v.choices) if v.choices else None,
                }
                for v in self.variables
            ],
            "constraints": list(self.constraints),
            "uncertain": list(self.uncertain),
            "counts": self.counts,
            "inside_volume": self.inside_volume,
            "boundary_volume": self.boundary_volume,
            "outside_volume": self.outside_volume,
            "nominal_inside_volume": self.nominal_inside_volume if self.nominal_inside is not None else None,
            "complete": self.complete,
            "stop_reason": self.stop_reason,
            "levels": self.levels,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed,
            "best_inside_box": self.best_inside_box(),
        }
        return s

    # -- export ---------------------------------------------------------------
    def to_json(self, path: str | os.PathLike[str] | None = None, boxes: bool = True) -> str:
        """JSON text of the summary (and the boxes, SI units); written atomically to ``path``."""
        data = self.summary()
        data["variables"] = [
            {k: (None if isinstance(x, float) and not math.isfinite(x) else x) for k, x in v.items()}
            for v in data["variables"]
        ]
        if boxes:
            for key in ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary"):
                arr = getattr(self, key)
                data[key] = None if arr is None else arr.tolist()
            data["inside_margin"] = [m if math.isfinite(m) else None for m in self.inside_margin.tolist()]
        text = json.dumps(data, indent=1 if not boxes else None, allow_nan=False)
        if path is not None:
            write_bytes(path, text.encode())
        return text

    def save_npz(self, path: str | os.PathLike[str]) -> None:
        """All box arrays and the summary (as JSON text) in one ``.npz`` (``numpy.load``
        reads it), written atomically and streamed: each array is compressed into the
        file as it is written, never held as a whole archive in memory."""
        arrays = {k: getattr(self, k) for k in ("inside", "boundary", "outside", "inside_margin")}
        for k in ("nominal_inside", "nominal_boundary"):
            if getattr(self, k) is not None:
                arrays[k] = getattr(self, k)
        arrays["summary_json"] = np.array(self.to_json(boxes=False))

        def write(fh: IO[bytes]) -> None:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
                for key, arr in arrays.items():
                    with zf.open(key + ".npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, np.asanyarray(arr), allow_pickle=False)

        write_stream(path, write)

    # -- plot -----------------------------------------------------------------
    def title(self, x: str | None = None, y: str | None = None) -> str:
        """The plot's title: the name, every requirement with its threshold (SI units),
        and whether the paving is partial (with the reason) or a projection."""
        lines = [self.name, "; ".join(self.constraints)]
        notes = []
        if not self.complete:
            notes.append(f"PARTIAL: {self.stop_reason} (unfinished boxes shown as boundary)")
        if len(self.variables) > 2:
            others = [v.name for v in self.variables if v.name not in (x, y)]
            notes.append(f"projection onto ({x}, {y}) of {len(self.variables)} variables (over {', '.join(others)})")
        return "\n".join(lines + notes)

    def plot(
        self,
        path: str | os.PathLike[str] | None = None,
        x: str | None = None,
        y: str | None = None,
        ax: Any = None,
        title: str | None = None,
        show_nominal: bool = True,
    ) -> Any:
        """Project the paving onto variables ``x``, ``y`` (default: the first two continuous).

        Colours: inside green, boundary yellow, outside light grey; the nominal feasible
        set, when known, is light blue beneath them (visible where only nominal parts
        pass). Axes are in the variables' display units. For ``d > 2`` boxes of
        different statuses overlap in projection;
        they are drawn outside, boundary, inside (inside on top: "some design above this
        point is guaranteed"). Saved atomically to ``path`` (PNG/PDF/SVG) when given.
        """
        import matplotlib

        if ax is None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection

        names = [v.name for v in self.variables]
        cont = [v.name for v in self.variables if not v.discrete] + [v.name for v in self.variables if v.discrete]
        x = x or cont[0]
        y = y or (cont[1] if len(cont) > 1 else cont[0])
        for nm in (x, y):
            if nm not in names:
                raise ValueError(f"plot: unknown variable {nm!r}; known: {names}")
        ix, iy = names.index(x), names.index(y)
        vx, vy = self.variables[ix], self.variables[iy]
        own = ax is None
        if own:
            fig, ax = plt.subplots(figsize=(7, 5))
        else:
            fig = ax.figure

        def polys(arr: np.ndarray) -> np.ndarray:
            a0, a1 = arr[:, ix, 0] / vx.display_scale, arr[:, ix, 1] / vx.display_scale
            b0, b1 = arr[:, iy, 0] / vy.display_scale, arr[:, iy, 1] / vy.display_scale
            if vx.discrete:  # give a discrete value a visible width
                a0, a1 = a0 - 0.4 * _gap(vx), a1 + 0.4 * _gap(vx)
            if vy.discrete:
                b0, b1 = b0 - 0.4 * _gap(vy), b1 + 0.4 * _gap(vy)
            return np.stack(
                [np.stack([a0, b0], -1), np.stack([a1, b0], -1), np.stack([a1, b1], -1), np.stack([a0, b1], -1)], 1
            )

        projection = len(self.variables) > 2
        styles = [("outside", "#d9d9d9", "outside")]
        if show_nominal and self.nominal_inside is not None and self.uncertain:
            # under the robust boxes: what stays visible is where only nominal parts pass
            styles.append(("nominal_inside", "#9cc3ee", "inside for nominal parts only"))
        boundary = ("boundary", "#e07b00", "boundary (drawn at least 1 px wide)")
        inside = ("inside", "#3a9d5d", "inside (every part)")
        # the boundary is thinner than eps, often below a pixel: its boxes get an edge
        # line of their colour so that they show. In 2-D no boxes overlap and it is
        # drawn last; in a projection inside stays on top ("some design above this
        # point is guaranteed")
        styles += [boundary, inside] if projection else [inside, boundary]
        for key, colour, label in styles:
            arr = getattr(self, key)
            if len(arr):
                edge = colour if key == "boundary" else "none"
                ax.add_collection(
                    PolyCollection(polys(arr), facecolors=colour, edgecolors=edge, linewidths=0.8, label=label)
                )
        ax.set_xlim(vx.lo / vx.display_scale, vx.hi / vx.display_scale)
        ax.set_ylim(vy.lo / vy.display_scale, vy.hi / vy.display_scale)
        if vx.discrete:
            ax.set_xlim(vx.lo / vx.display_scale - _gap(vx), vx.hi / vx.display_scale + _gap(vx))
        if vy.discrete:
            ax.set_ylim(vy.lo / vy.display_scale - _gap(vy), vy.hi / vy.display_scale + _gap(vy))
        ax.set_xlabel(_micro(vx.label))
        ax.set_ylabel(_micro(vy.label))
        ax.set_title(title or self.title(x, y), fontsize=10)
        # outside the axes: never hides a box, and loc="best" would search the position
        # against every polygon (minutes for 10^5 boxes)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
        if path is not None:
            save_figure(fig, path, dpi=130, bbox_inches="tight")
            if own:
                plt.close(fig)
        return ax


def _micro(text: str) -> str:
    """``um`` written as ``µm`` (the unit names of the specs are ASCII)."""
    return text.replace("[um]", "[µm]").replace(" um", " µm")


def _gap(v: Variable) -> float:
    if not v.choices or len(v.choices) < 2:
        return max(abs(v.lo), 1e-300) * 0.1 / v.display_scale
    return float(np.min(np.diff(v.choices))) / v.display_scale
