"""Soundness campaign (bounded): every public model quantity, random (box, point) pairs.

For each quantity of ``robustpiezo.model.QUANTITIES`` and each outer box of
``robustpiezo.testing.campaign_boxes()`` (the paper's tolerance box, the observer
design's box, the whole physical ranges), random sub-boxes are evaluated as one
interval array and one point per box is evaluated rigorously at 50 digits (mpmath
interval arithmetic); no point value may escape. A subset of the boxes is evaluated
with pyinterval scalars as well: the point value must lie in that enclosure too and
the kernel's and pyinterval's enclosures must intersect.

The budget is bounded for CI (``ROBUSTPIEZO_CAMPAIGN_PAIRS`` pairs per quantity and
box, default 120; about 20 s in all on the reference machine); the counts are printed.
``benchmarks/soundness_campaign.py --pairs 100000`` runs the long campaign.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from robustpiezo import model
from robustpiezo.testing import campaign_boxes, soundness_campaign

PAIRS = int(os.environ.get("ROBUSTPIEZO_CAMPAIGN_PAIRS", "120"))
PYINTERVAL_PAIRS = max(PAIRS // 6, 1)
BOXES = campaign_boxes()
#: the quantities that read the tau_p step or the bias-current shift
CALIBRATION_STEP_QUANTITIES = ("yhat_error_calibrated", "cal_s0", "cal_g0", "cal_tau0")

try:
    import interval  # noqa: F401 - optional scalar reference

    HAVE_PYINTERVAL = True
except ImportError:  # pragma: no cover - Python >= 3.12 without crlibm
    HAVE_PYINTERVAL = False


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(model.QUANTITIES))
def test_no_escape(name, report):
    q = model.QUANTITIES[name]
    failures = []
    total = {"pairs": 0, "escapes": 0, "undecided": 0, "refused": 0, "pyi": 0, "pyi_esc": 0, "disjoint": 0}
    per_box, ratios = [], []
    for seed, (box_name, outer) in enumerate(BOXES.items()):
        if box_name == "calibrated+tau" and name not in CALIBRATION_STEP_QUANTITIES:
            continue  # the other quantities do not read the step's parameters
        res = soundness_campaign(
            name,
            q.func,
            outer,
            PAIRS,
            seed=seed,
            pyinterval_pairs=PYINTERVAL_PAIRS if HAVE_PYINTERVAL else 0,
        )
        # every pair is accounted for: decided, undecided or refused
        assert res.pairs + res.undecided + res.refused == PAIRS
        for key, v in (
            ("pairs", res.pairs),
            ("escapes", res.escapes),
            ("undecided", res.undecided),
            ("refused", res.refused),
            ("pyi", res.pyinterval_pairs),
            ("pyi_esc", res.pyinterval_escapes),
            ("disjoint", res.disjoint),
        ):
            total[key] += v
        per_box.append(f"{box_name} {res.pairs}")
        ratios.extend(res.width_ratios)
        if not res.ok:
            failures.extend(res.examples)
    ratio = f"{np.median(ratios):.3g}" if ratios else "-"
    report(
        f"campaign {name}: {total['pairs']} pairs ({', '.join(per_box)}), {total['escapes']} escapes, "
        f"{total['undecided']} undecided, {total['refused']} refused; pyinterval {total['pyi']} pairs, "
        f"{total['pyi_esc']} escapes, {total['disjoint']} disjoint, median width ratio {ratio}"
    )
    assert not failures, "\n".join(failures)


@pytest.mark.slow
def test_observer_quantities_are_decided_somewhere():
    # The campaign must not pass vacuously: on the observer design's box, where dp is
    # bounded away from 0, the observer quantities are evaluated (not refused).
    for name in ("observer_gain", "yhat_error"):
        res = soundness_campaign(name, model.QUANTITIES[name].func, BOXES["observer"], 40, seed=7)
        assert res.refused == 0 and res.pairs == 40 and res.escapes == 0
