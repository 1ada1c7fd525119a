"""Design specs as data: TOML round trip, bad input named by file and key, a small query."""

from __future__ import annotations

import numpy as np
import pytest

from robustpiezo import design
from robustpiezo.design import DesignSpec, Requirement, SpecError, VariableSpec


def _write(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


GOOD = """
name = "t"
[variables]
L = { range = ["5e-3", "30e-3"], eps = "1e-3", display = "mm" }
h = { range = ["50e-6", "300e-6"], eps = "10e-6", display = "um", sets = ["hah", "hal"] }
[[constraints]]
quantity = "y"
abs = true
at_least = "100e-6"
inputs = { u = "100" }
[[constraints]]
quantity = "f_r"
at_least = "400"
[parameters]
defaults = false
d31a = { rel = "0.10" }
"""


def test_default_spec_loads_and_validates():
    spec = design.load()
    assert {v.name for v in spec.variables} == {"L", "h"}
    assert spec.problem().uncertain


def test_toml_round_trip(tmp_path):
    spec = design.load(_write(tmp_path, GOOD))
    again = design.load(_write(tmp_path, design.to_toml(spec)))
    assert again.variables == spec.variables
    assert again.requirements == spec.requirements
    a, b = spec.problem(), again.problem()
    assert [(u.name, u.lo, u.hi) for u in a.uncertain] == [(u.name, u.lo, u.hi) for u in b.uncertain]


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (('range = ["5e-3", "30e-3"]', 'range = ["30e-3", "5e-3"]'), "variables.L"),
        (('eps = "1e-3"', 'eps = "0"'), "variables.L"),
        (('eps = "1e-3"', 'eps = "1"'), "variables.L"),
        (('quantity = "f_r"', 'quantity = "f_rr"'), "constraints[1].quantity"),
        (('sets = ["hah", "hal"]', 'sets = ["hah", "nope"]'), "variables.h"),
        (('at_least = "400"', 'at_least = "abc"'), "constraints[1].at_least"),
    ],
)
def test_bad_input_names_file_and_key(tmp_path, edit, key):
    path = _write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(SpecError) as exc:
        design.load(path)
    assert str(path) in str(exc.value) and key in str(exc.value)


def test_memory_estimate_refused_before_work(tmp_path):
    path = _write(tmp_path, GOOD.replace('eps = "1e-3"', 'eps = "1e-12"').replace('eps = "10e-6"', 'eps = "1e-13"'))
    with pytest.raises(SpecError, match="eps"):
        design.solve(design.load(path))


def test_small_robust_query_inside_boxes_meet_the_specs():
    from robustpiezo import model, parameters

    spec = DesignSpec(
        "small",
        (VariableSpec("L", (10e-3, 30e-3), 2e-3), VariableSpec("h", (100e-6, 300e-6), 20e-6, sets=("hah", "hal"))),
        (Requirement("y", at_least=100e-6, abs=True, inputs={"u": 100.0}),),
        None,
    )
    pv = design.solve(spec, nominal=False, refine_slices=0)
    assert len(pv.inside)
    # float spot checks at the corners of inside boxes, at the worst tolerance corners
    for b in pv.inside[:50]:
        for length in b[0]:
            for h in b[1]:
                for d in (-352e-12, -288e-12):
                    for s in (15.2e-12, 16.8e-12):
                        p = parameters.nominal(L=length, hah=h, hal=h, d31a=d, s11a=s, u=100.0)
                        assert abs(model.QUANTITIES["y"].func(p)) >= 100e-6 * (1 - 1e-12)
    assert np.isfinite(pv.inside_volume)
