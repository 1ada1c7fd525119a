"""The enclosure engine: soundness, exactness on monotone and closed-form cases, paper numbers."""

from __future__ import annotations

from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustpiezo import model, numeric
from robustpiezo.bounds import as_box, bound, bound_many
from robustpiezo.intervals import Interval, interval
from robustpiezo.uncertainty import ToleranceSet

HEADLINE = ["y", "f_r", "F_b", "dp", "uo", "yhat_error"]


def _box():
    b = ToleranceSet.defaults().to_box()
    b["y"] = Interval(-300e-6, 300e-6)
    b["t"] = Interval(0.0, 10.0)
    return b


_ENCLOSURES: dict[str, object] = {}


def _enclosure(name):
    if name not in _ENCLOSURES:
        box = _box()
        if name != "yhat_error":
            box["y"] = interval(0)
            box["t"] = interval(1) if name != "uo" else box["t"]
        _ENCLOSURES[name] = (bound(model.QUANTITIES[name].func, box), box)  # no time limit: machine-independent
    return _ENCLOSURES[name]


def test_closed_form_range_x_times_one_minus_x():
    # x(1 - x) on [0, 1] has the range [0, 1/4] exactly; naive evaluation gives [0, 1]
    e = bound(lambda p: p["x"] * (1 - p["x"]), {"x": Interval(0.0, 1.0)})
    assert float(e.outer.lo) <= 0 and float(e.outer.hi) >= 0.25
    assert float(e.inner.lo) >= 0 and float(e.inner.hi) <= 0.25
    assert float(e.outer.hi) - 0.25 < 1e-12 and float(e.outer.lo) > -1e-12
    assert e.ratio <= 1.01 and e.converged


def test_closed_form_two_dimensions():
    # (x - y)^2 + x*y on [-1, 2] x [-1, 1]: min 0 at (0, 0) ... of x^2 - xy + y^2 >= 0,
    # max at (2, -1): 4 + 2 + 1 = 7
    e = bound(lambda p: (p["x"] - p["y"]) ** 2 + p["x"] * p["y"], {"x": Interval(-1.0, 2.0), "y": Interval(-1.0, 1.0)})
    assert float(e.outer.lo) <= 0 <= float(e.inner.lo) + 1e-9
    assert float(e.inner.hi) <= 7 <= float(e.outer.hi)
    assert e.ratio <= 1.01


def test_monotone_case_is_exact_up_to_rounding():
    f = lambda p: p["a"] * p["b"] / (p["c"] + p["a"])  # noqa: E731 - increasing in a, b; decreasing in c
    box = {"a": Interval(1.0, 2.0), "b": Interval(3.0, 5.0), "c": Interval(0.5, 1.0)}
    e = bound(f, box)
    lo, hi = 1 * 3 / (1 + 1), 2 * 5 / (0.5 + 2)
    assert float(e.outer.lo) <= lo <= float(e.outer.lo) + 1e-14
    assert float(e.outer.hi) - 1e-14 <= hi <= float(e.outer.hi)
    # b and c are provably monotone on the whole box; a only on sub-boxes (dependency)
    assert e.monotone["b"] == 1 and e.monotone["c"] == -1
    assert e.ratio < 1 + 1e-12


def test_non_monotone_with_interior_optimum():
    # sqrt(x) - x on [0, 1]: max 1/4 at x = 1/4 (interior), min 0 at the ends
    e = bound(lambda p: numeric.sqrt(p["x"]) - p["x"], {"x": Interval(0.0, 1.0)})
    assert float(e.outer.hi) >= 0.25 and float(e.outer.hi) - 0.25 < 1e-3
    assert abs(e.argmax["x"] - 0.25) < 1e-3


@pytest.mark.parametrize("name", HEADLINE)
def test_headline_quantities_are_tight_and_contain_monte_carlo(name):
    e, box = _enclosure(name)
    f = model.QUANTITIES[name].func
    assert e.ratio <= 1.01, (name, e.ratio)
    assert bool(e.outer.subset(e.natural))
    assert bool(e.inner.subset(e.outer))
    rng = np.random.default_rng(7)
    p = {k: float(v.mid()) for k, v in box.items()}
    n = 4000
    for k in e.variables:
        u = rng.random(n)
        p[k] = float(box[k].lo) + u * (float(box[k].hi) - float(box[k].lo))
    vals = f(p)
    scale = max(abs(float(e.outer.lo)), abs(float(e.outer.hi)))
    assert np.all(vals >= float(e.outer.lo) - 1e-12 * scale)
    assert np.all(vals <= float(e.outer.hi) + 1e-12 * scale)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(HEADLINE), st.data())
def test_random_points_never_escape_the_enclosure(name, data):
    e, box = _enclosure(name)
    f = model.QUANTITIES[name].func
    p = dict(box)
    for k in e.variables:
        lo, hi = float(box[k].lo), float(box[k].hi)
        # vertices are where monotone extremes sit: draw them often
        x = data.draw(st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi)), label=k)
        p[k] = Interval(x)
    v = f(p)  # interval evaluation at a point: contains the true value there
    assert float(v.hi) >= float(e.outer.lo), (name, v, e.outer)
    assert float(v.lo) <= float(e.outer.hi), (name, v, e.outer)


def test_paper_mode_reference_numbers():
    # reference numbers (docs/MODEL.md section 10) (consistent model, Table 1 compliances, lambda1 = 1.8751)
    ts = ToleranceSet.exact_nominal(hal="200e-6")
    box = ts.to_box()
    y = bound(model.QUANTITIES["y"].func, box)
    assert float(y.outer.mid()) == pytest.approx(210.98e-6, rel=5e-5)
    assert float(y.outer.wid()) < 1e-15
    fr = bound(model.QUANTITIES["f_r"].func, box)
    # the engine uses the exact lambda1; the reference uses 1.8751: ratio (1.87510407/1.8751)^2
    assert float(fr.outer.mid()) == pytest.approx(537.7 * (1.875104068711961 / 1.8751) ** 2, rel=2e-4)
    dp = bound(model.QUANTITIES["dp"].func, box)
    assert bool(dp.outer.contains(0.0))
    box = ToleranceSet.exact_nominal(hal="180e-6").to_box()
    assert float(bound(model.QUANTITIES["y"].func, box).outer.mid()) == pytest.approx(232.4e-6, rel=3e-4)
    assert float(bound(model.QUANTITIES["dp"].func, box).outer.mid()) == pytest.approx(-1.233e-7, rel=1e-3)


def test_bound_many_matches_individual_bounds():
    f = lambda p: p["x"] * (1 - p["x"]) + p["y"]  # noqa: E731
    boxes = [{"x": Interval(a, a + 0.5), "y": Interval(0.0, 0.1)} for a in (0.0, 0.25, 0.5)]
    many = bound_many(f, boxes)
    for b, e in zip(boxes, many, strict=True):
        one = bound(f, b)
        assert bool(e.outer.subset(one.natural)) and bool(one.outer.subset(e.natural))
        x = np.linspace(float(b["x"].lo), float(b["x"].hi), 101)
        for yy in (0.0, 0.1):
            vals = x * (1 - x) + yy
            assert vals.min() >= float(e.outer.lo) - 1e-15 and vals.max() <= float(e.outer.hi) + 1e-15
        assert e.ratio <= 1.01


def test_drivers_rank_the_width():
    f = lambda p: 10 * p["a"] + p["b"]  # noqa: E731
    e = bound(f, {"a": Interval(0.0, 1.0), "b": Interval(0.0, 1.0)})
    assert [n for n, _ in e.drivers] == ["a", "b"]
    assert e.drivers[0][1] == pytest.approx(10 / 11, rel=1e-9)


def test_time_limit_still_gives_a_guaranteed_bound():
    f = lambda p: (p["x"] - p["y"]) ** 2 * (p["x"] + p["y"] - 1) ** 2 - p["x"] * p["y"]  # noqa: E731
    box = {"x": Interval(-1.0, 1.0), "y": Interval(-1.0, 1.0)}
    e = bound(f, box, max_time=0.01, max_iter=2)
    g = np.linspace(-1, 1, 201)
    x, y = np.meshgrid(g, g)
    vals = (x - y) ** 2 * (x + y - 1) ** 2 - x * y
    assert vals.min() >= float(e.outer.lo) - 1e-12 and vals.max() <= float(e.outer.hi) + 1e-12


def test_bad_boxes():
    with pytest.raises(ValueError, match="unbounded"):
        bound(lambda p: p["x"], {"x": Interval(0.0, np.inf)})
    with pytest.raises(ValueError, match="empty"):
        bound(lambda p: p["x"], {"x": Interval.empty()})
    with pytest.raises(KeyError):
        bound(lambda p: p["x"], {"x": Interval(0.0, 1.0)}, wrt=["z"])
    with pytest.raises(ValueError, match="lo > hi"):
        as_box({"x": Interval(2.0, 1.0)})


# ---------------------------------------------------------------------------- printing
def _parse_range(text: str, label: str) -> tuple[Fraction, Fraction, str]:
    """``label [a, b] unit`` in ``text`` -> (a, b) in SI units, exactly, and the unit."""
    from robustpiezo.formatting import unit_exponent

    a, rest = text.split(f"{label} [")[1].split(", ", 1)
    b, rest = rest.split("] ", 1)
    unit = rest.split(" ")[0]
    scale = Fraction(10) ** unit_exponent(unit)
    return Fraction(Decimal(a)) * scale, Fraction(Decimal(b)) * scale, unit


def test_enclosure_prints_one_short_line_with_its_unit_on_the_safe_side():
    box = ToleranceSet.defaults().to_box() | {"u": interval("100")}
    enc = bound(model.QUANTITIES["y"], box)
    text = str(enc)
    assert "\n" not in text and len(text) < 200 and enc.unit == "m" and "d31a" in text
    lo, hi, unit = _parse_range(text, "outer")
    assert unit == "µm" and lo <= Fraction(float(enc.outer.lo)) and Fraction(float(enc.outer.hi)) <= hi
    lo, hi, _ = _parse_range(text, "inner")
    assert Fraction(float(enc.inner.lo)) <= lo <= hi <= Fraction(float(enc.inner.hi))
    # a bare function has no unit to print; its numbers stay in the function's own unit
    assert bound(model.QUANTITIES["y"].func, box).unit == ""


@pytest.mark.parametrize(
    ("unit", "value", "expected"),
    [
        ("m", 3.1e-4, "µm"),
        ("m", 0.02, "mm"),
        ("m", 2.0, "m"),
        ("m", 4e-12, "nm"),
        ("Hz", 537.7, "Hz"),
        ("Hz", 8.6e3, "kHz"),
        ("C/m", -1.2e-7, "nC/m"),
        ("V", 27.9, "V"),
        ("N m^2", 1e-3, "N m^2"),
        ("m", 0.0, "m"),
    ],
)
def test_readable_unit_reads_one_to_a_thousand(unit, value, expected):
    from robustpiezo.bounds import readable_unit

    assert readable_unit(unit, Interval(min(0.0, value), max(0.0, value))) == expected


def _sub(draw, iv):
    """A random sub-interval of ``iv`` (often sharing an end, sometimes a point)."""
    lo, hi = float(iv.lo), float(iv.hi)
    if hi == lo:
        return iv
    a, b = sorted(draw(st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi))) for _ in range(2))
    return Interval(a, b)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(model.QUANTITIES)), st.data())
def test_every_quantity_on_random_sub_boxes_encloses_its_exact_values(name, data):
    """bound() of any model quantity over a random sub-box of the tolerance box (y, t
    included): the exact value (50 digits) at random points and at the witnesses lies in
    the outer enclosure, and the witnesses attain the inner ends (session 7 campaign:
    46 quantities x 3 sub-boxes x 12 points, 3 seeds, held). Not checked: a degenerate
    inner [x, x], which bound() reports when the range is thinner than the rounding of its
    point evaluations (e.g. a point box) and which need not be attained (known, open)."""
    from robustpiezo.testing import classify, reference_value

    q = model.QUANTITIES[name]
    box = {k: _sub(data.draw, v) for k, v in _box().items()}
    e = bound(q.func, box, local=False, max_iter=30)
    lo, hi = float(e.outer.lo), float(e.outer.hi)
    points = []
    if e.argmin is not None:
        points.append(("argmin", {**{k: float(v.lo) for k, v in box.items()}, **e.argmin}))
    if e.argmax is not None:
        points.append(("argmax", {**{k: float(v.lo) for k, v in box.items()}, **e.argmax}))
    for i in range(4):
        ends = {k: (float(v.lo), float(v.hi)) for k, v in box.items()}
        pt = {k: data.draw(st.one_of(st.sampled_from(ab), st.floats(*ab)), label=f"{k}{i}") for k, ab in ends.items()}
        points.append(("random", pt))
    thin = e.inner is None or float(e.inner.lo) == float(e.inner.hi)
    for what, pt in points:
        ref = reference_value(q.func, pt)
        assert classify(ref, lo, hi) != "escape", (name, what, pt, e.outer, ref)
        if what == "argmin" and not thin:
            assert classify(ref, -np.inf, float(e.inner.lo)) != "escape", (name, pt, e.inner, ref)
        if what == "argmax" and not thin:
            assert classify(ref, float(e.inner.hi), np.inf) != "escape", (name, pt, e.inner, ref)
