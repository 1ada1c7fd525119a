"""``verify`` of an inline paving result reads it piece by piece (issue 15 item 4).

:func:`robustpiezo.paving.storage.read_inline` parses each box array of the text into a
float64 array, a piece of at most ``READ_PIECE`` bytes at a time, instead of building the
whole text and its lists; what is not laid out as ``write_inline`` writes it is read
whole, as before. Checked here: the numbers are the text's, bit for bit (float64 ->
repr -> float is exact: subnormals, -0.0, the largest and smallest floats); the content
hash is the whole-text reader's; the memory is that of the arrays (tracemalloc, not
time); ``verify`` prints exactly what the whole-text reading prints; and every malformed
or forged file is rejected with a message naming the file and the field.
"""

from __future__ import annotations

import json
import math
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from robustpiezo import cli, inputs, results
from robustpiezo.paving import storage

pytestmark = pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")

COARSE = ["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1"]
SPECIAL = [
    5e-324,  # the smallest subnormal
    2.225073858507201e-308,  # the largest subnormal
    2.2250738585072014e-308,  # the smallest normal
    1.7976931348623157e308,  # the largest float
    -1.7976931348623157e308,
    -0.0,
    0.0,
    0.1,
    1 / 3,
    9007199254740993.0,  # 2**53 + 1 rounds to 2**53: written as the float it is
    1e22,
    1e23,
    -5e-324,
]


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """The coarse query's inline result, as a file (indent 1) and as stdout (no indent)."""
    d = tmp_path_factory.mktemp("streamed")
    assert cli.main([*COARSE, "--json", str(d / "file.json"), "--json-boxes", "inline"]) == 0
    return d / "file.json"


@pytest.fixture(scope="module")
def stdout_form(coarse, tmp_path_factory):
    """The same result as ``--json -`` writes it (one line, ``", "`` separators)."""
    data = json.loads(coarse.read_text())
    path = tmp_path_factory.mktemp("stdout") / "s.json"
    path.write_text(json.dumps(data, sort_keys=True, allow_nan=False) + "\n")
    return path


def _whole(path: Path) -> dict:
    return results.load_result(path, check_hash=False)


def _arrays(data: dict) -> dict[str, np.ndarray]:
    return {k: v.array for k, v in data["payload"].items() if isinstance(v, results.InlineArray)}


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def _as_lists(data: dict, key: str) -> np.ndarray:
    """The whole-text reader's list for ``key`` as the float64 array it stands for."""
    raw = data["payload"][key]
    if key == "inside_margin":
        return np.array([math.inf if m is None else m for m in raw], dtype=np.float64)
    return np.array(raw, dtype=np.float64) if raw else np.zeros((0, 0, 2))


def _check_same(path: Path) -> dict:
    """The streamed reading of ``path`` against the whole-text one: every field equal, every
    box array the same floats bit for bit, the same content hash. Returns the streamed data."""
    streamed = storage.read_inline(path)
    assert streamed is not None, "not read piece by piece"
    whole = _whole(path)
    assert list(streamed) == list(whole) and list(streamed["payload"]) == list(whole["payload"])
    arrays = _arrays(streamed)
    assert {"inside", "boundary", "outside", "inside_margin"} <= set(arrays)
    for k, v in whole.items():
        if k != "payload":
            assert streamed[k] == v, k
    for k, v in whole["payload"].items():
        if k in arrays:
            assert _same_bits(arrays[k], _as_lists(whole, k)), k
        else:
            assert streamed["payload"][k] == v, k
    assert results.content_hash(streamed) == results.content_hash(whole)
    return streamed


# ------------------------------------------------------------------ the same numbers, the same hash
@pytest.mark.parametrize("piece", [31, 4097, 1 << 20])
def test_streamed_reading_is_the_whole_reading_for_every_piece_size(piece, coarse, stdout_form, monkeypatch):
    monkeypatch.setattr(storage, "READ_PIECE", piece)  # pieces cut numbers, keys and rows anywhere
    for path in (coarse, stdout_form):
        data = _check_same(path)
        assert data["sha256"] == results.content_hash(data)  # the file as written: its hash holds


def _envelope(arrays: dict[str, np.ndarray], payload: dict | None = None) -> dict:
    return results.make_result(
        "paving",
        parameters={"L": "20e-3"},
        tolerances={"d31a": ("-352e-12", "-288e-12")},
        payload={"counts": {"inside": 1}, "nominal_inside": None, "zeta": "after the arrays", **(payload or {})},
    )


def _write(path: Path, arrays: dict[str, np.ndarray], indent: int | None = None) -> str:
    with open(path, "w") as fh:
        digest = storage.write_inline(fh.write, _envelope(arrays), arrays, indent=indent)
        fh.write("\n")
    return digest


@pytest.mark.parametrize("indent", [None, 1])
def test_extreme_floats_round_trip_exactly(indent, tmp_path, monkeypatch):
    """The writer writes ``repr`` of each float64 and Python's ``float`` of that text is
    the same float (the shortest repr that round-trips, correctly rounded parsing), so
    the array read is the array written, bit for bit, for any finite float."""
    monkeypatch.setattr(storage, "READ_PIECE", 97)
    rng = np.random.default_rng(11)
    bits = rng.integers(0, 2**64, size=4000, dtype=np.uint64)
    random = bits.view(np.float64)
    random = random[np.isfinite(random)]
    near = np.nextafter(np.array(SPECIAL[:3] + SPECIAL[5:]), np.inf)  # the floats just above
    values = np.concatenate([np.array(SPECIAL), random, near])
    values = values[: values.size // 2 * 2]
    pairs = np.sort(values.reshape(-1, 2), axis=1)  # lo <= hi; -0.0 and 0.0 keep their sign bits
    inside = pairs.reshape(-1, 1, 2)
    margin = np.where(rng.random(inside.shape[0]) < 0.1, np.inf, np.abs(pairs[:, 0]))
    arrays = {"inside": inside, "boundary": inside[:0], "outside": inside[::-1].copy(), "inside_margin": margin}
    path = tmp_path / "x.json"
    digest = _write(path, arrays, indent)
    data = _check_same(path)
    got = _arrays(data)
    for k, a in arrays.items():
        want = np.zeros((0, 0, 2)) if a.shape[0] == 0 else a  # payload_boxes' empty array
        assert _same_bits(got[k], want), k
    assert np.signbit(got["inside"]).sum() == np.signbit(inside).sum()  # -0.0 stays -0.0
    assert 5e-324 in got["inside"] and 1.7976931348623157e308 in got["inside"]
    assert data["sha256"] == digest == results.content_hash(data)


def test_a_large_inline_file_is_read_in_the_memory_of_its_arrays(tmp_path, monkeypatch):
    """tracemalloc peak of the streamed reading and hashing of 40k boxes (6.6 MB of text,
    2.2 MB as float64): the arrays, the largest one twice (its pieces and their
    concatenation), and one piece being read (its depths, its text, its rows as lists:
    ~16 times READ_PIECE) or hashed (InlineArray.ROWS rows as lists). That is less than
    the text itself, which is never held whole; the whole-text reading holds every number
    as a list item (~16 times the arrays)."""
    monkeypatch.setattr(storage, "READ_PIECE", 1 << 14)
    rng = np.random.default_rng(5)
    n = 40_000
    lo = rng.random((n, 2)) * np.array([1e-2, 1e-4])
    inside = np.stack([lo, lo + rng.random((n, 2)) * 1e-6], axis=-1)
    arrays = {"inside": inside, "outside": inside[: n // 2].copy(), "inside_margin": rng.random(n)}
    path = tmp_path / "big.json"
    _write(path, arrays)
    nbytes = sum(a.nbytes for a in arrays.values())
    bound = nbytes + inside.nbytes + 24 * storage.READ_PIECE + (1 << 20)  # + the rows being hashed
    assert path.stat().st_size > 1.25 * bound  # JSON text: ~22 bytes a number, 8 as float64
    tracemalloc.start()
    try:
        data = results.load_result(path, check_hash=False, streamed=True)
        assert data["sha256"] == results.content_hash(data)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert all(isinstance(data["payload"][k], results.InlineArray) for k in arrays)
    assert peak < bound, (peak, nbytes)


# ------------------------------------------------------------------ verify: the same report
def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        status = cli.main(argv)
    except SystemExit as exc:
        status = exc.code
    out = capsys.readouterr()
    return status, out.out, out.err


def _whole_only(monkeypatch) -> None:
    monkeypatch.setattr(storage, "read_inline", lambda path: None)


@pytest.mark.parametrize("extra", [[], ["--all"], ["--max-evaluations", "1"]])
def test_verify_prints_what_the_whole_reading_prints(extra, coarse, stdout_form, capsys, monkeypatch):
    for path in (coarse, stdout_form):
        got = _run(["verify", str(path), *extra], capsys)
        with monkeypatch.context() as m:
            _whole_only(m)
            want = _run(["verify", str(path), *extra], capsys)
        assert got == want
        if extra[:1] == ["--max-evaluations"]:
            assert got[0] == 1 and "UNPROVED" in got[1] and "NOT VERIFIED" in got[1]
        else:
            assert got[0] == 0 and "  VERIFIED" in got[1] and "6 claims: 6 hold" in got[1]


def test_verify_refuses_arrays_beyond_the_memory_budget(coarse, capsys, monkeypatch):
    monkeypatch.setattr(inputs, "MEMORY_BUDGET_BYTES", 20_000)  # the coarse arrays: ~100 kB
    status, out, err = _run(["verify", str(coarse)], capsys)
    assert status == 2 and not out
    assert str(coarse) in err and "memory budget of 20000 bytes" in err and "payload." in err


# ------------------------------------------------------------------ malformed and forged files
def _text(path: Path) -> str:
    return path.read_text()


def _rehashed(text: str) -> str:
    """The forger's step: the documented content hash recomputed over the edited text."""
    data = json.loads(text)
    data["sha256"] = results.content_hash(data)
    return json.dumps(data, sort_keys=True, allow_nan=False)


def _first_box_number(text: str) -> re.Match:
    start = text.index('"inside": [')
    return re.compile(r"-?\d+\.\d+(?:e-?\d+)?").search(text, start)


def _verify_text(text: str, tmp_path: Path, capsys, monkeypatch) -> tuple[int, str, str]:
    """``verify`` of ``text`` (a small budget: a forged box can be slow to bisect), the
    report asserted equal to the whole-text reading's."""
    path = tmp_path / "forged.json"
    path.write_text(text)
    argv = ["verify", str(path), "--max-evaluations", "64"]
    got = _run(argv, capsys)
    with monkeypatch.context() as m:
        _whole_only(m)
        assert _run(argv, capsys) == got
    return got


@pytest.mark.parametrize("where", ["in a box array", "in the envelope", "at the end"])
def test_truncated_file_is_refused(where, coarse, tmp_path, capsys, monkeypatch):
    text = _text(coarse)
    cut = {
        "in a box array": _first_box_number(text).start() + 3,
        "in the envelope": text.index('"claims"') + 40,
        "at the end": len(text.rstrip()) - 1,  # the closing brace
    }[where]
    status, out, err = _verify_text(text[:cut], tmp_path, capsys, monkeypatch)
    assert status == 2 and not out and "not valid JSON" in err and "forged.json" in err


def test_a_changed_digit_is_rejected(coarse, tmp_path, capsys, monkeypatch):
    text = _text(coarse)
    m = _first_box_number(text)
    digit = m.start() + m.group().index(".") + 3
    changed = text[:digit] + ("1" if text[digit] != "1" else "2") + text[digit + 1 :]
    path = tmp_path / "forged.json"
    path.write_text(changed)
    assert storage.read_inline(path) is not None  # read piece by piece: its hash says the rest
    status, out, _ = _verify_text(changed, tmp_path, capsys, monkeypatch)
    assert status == 1 and "content hash: MISMATCH" in out and "REJECTED" in out and "NOT VERIFIED" in out


def test_a_changed_number_with_the_hash_recomputed_is_rejected(coarse, tmp_path, capsys, monkeypatch):
    data = json.loads(_text(coarse))
    (lo, hi) = data["payload"]["inside"][0][0]
    data["payload"]["inside"][0][0] = [(lo + hi) / 2, hi]  # a smaller box: its volume no longer adds up
    status, out, _ = _verify_text(_rehashed(json.dumps(data)), tmp_path, capsys, monkeypatch)
    assert status == 1 and "content hash: ok" in out and "payload not covered" in out and "NOT VERIFIED" in out


@pytest.mark.parametrize(
    "edit",
    [
        "kind",  # the envelope's key twice
        "inside",  # a payload box array twice, the genuine one last
        "spec",  # a key twice in a nested object
    ],
)
def test_a_key_given_twice_is_refused(edit, coarse, tmp_path, capsys, monkeypatch):
    """``json.loads`` keeps the last value of a key given twice: a file whose earlier value
    is a forger's would verify as the genuine one. Refused by both readers."""
    data = json.loads(_text(coarse))
    text = json.dumps(data, sort_keys=True, allow_nan=False)
    if edit == "kind":
        text = text.replace('"kind": "paving"', '"kind": "enclosure", "kind": "paving"', 1)
    elif edit == "inside":
        text = text.replace('"inside": [', '"inside": [[[0.0, 1.0], [0.0, 1.0]]], "inside": [', 1)
    else:
        text = text.replace('"spec": {', '"spec": {"name": "forged", ', 1)
    assert json.loads(text)["sha256"] == results.content_hash(json.loads(text))  # the hash alone would pass
    status, out, err = _verify_text(text, tmp_path, capsys, monkeypatch)
    assert status == 2 and not out and "appears twice in one object" in err and "forged.json" in err


@pytest.mark.parametrize(
    ("literal", "needle"),
    [
        ("NaN", "NaN is not allowed in a result"),
        ("Infinity", "Infinity is not allowed in a result"),
        ("-Infinity", "-Infinity is not allowed in a result"),
    ],
)
def test_a_non_finite_literal_in_a_box_is_refused(literal, needle, coarse, tmp_path, capsys, monkeypatch):
    text = _text(coarse)
    m = _first_box_number(text)
    status, out, err = _verify_text(text[: m.start()] + literal + text[m.end() :], tmp_path, capsys, monkeypatch)
    assert status == 2 and not out and needle in err


@pytest.mark.parametrize(
    ("rows", "row", "needle"),
    [
        ("one", "[[1.0, 2.0, 3.0], [1.0, 2.0]]", "not a list of boxes"),  # ragged
        ("one", "[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]", "not a list of boxes"),  # unlike the other rows
        ("all", "[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]", "boxes of shape (2, 3)"),  # triples
        ("all", "[[[1.0, 2.0]], [[1.0, 2.0]]]", "boxes of shape (2, 1, 2)"),  # nested one deeper
        ("all", "[1.0, 2.0]", "boxes of shape (2,)"),  # a pair, not a box
        ("one", "[[2.0, 1.0], [1.0, 2.0]]", "a box with a non-finite or inverted"),  # lo > hi
        ("one", '[["1.0", "2.0"], [1.0, 2.0]]', None),  # strings (read as numbers by the whole reader)
        ("one", "[{}, [1.0, 2.0]]", "not a list of boxes"),
        ("one", "[[1.0, 2.0], [1.0, null]]", "a box with a non-finite or inverted"),
    ],
)
def test_boxes_of_the_wrong_shape_are_refused(rows, row, needle, coarse, tmp_path, capsys, monkeypatch):
    data = json.loads(_text(coarse))
    inside = data["payload"]["inside"]
    for i in [1] if rows == "one" else range(len(inside)):  # the second row: the first fixes the shape
        inside[i] = json.loads(row)
    text = _rehashed(json.dumps(data))
    path = tmp_path / "forged.json"
    path.write_text(text)
    assert storage.read_inline(path) is None  # not laid out as written: read whole
    status, out, err = _verify_text(text, tmp_path, capsys, monkeypatch)
    if needle is None:  # a number as a string: the whole reader's verdict, which the tests above pin
        assert status in (1, 2)
    else:
        assert status == 2 and not out and "forged.json.payload.inside" in err and needle in err, err


@pytest.mark.parametrize(
    ("number", "status", "needle"),
    [
        ("1e999", 2, "overflows a float"),  # inf: no float holds it (session 7: refused naming it)
        ("-1e400", 2, "overflows a float"),
        ("1e-999", 2, "underflows to 0"),  # was read as 0.0: a changed number
        ("1" * 60, 2, "a box with a non-finite or inverted"),  # an integer too long to convert
        ("0", 1, "content hash: MISMATCH"),  # an integer: not what write_inline writes
    ],
)
def test_huge_exponents_and_integers_are_refused(number, status, needle, coarse, tmp_path, capsys, monkeypatch):
    text = _text(coarse)
    m = _first_box_number(text)
    got = _verify_text(text[: m.start()] + number + text[m.end() :], tmp_path, capsys, monkeypatch)
    assert got[0] == status and needle in got[1] + got[2], got
    if status == 1:
        assert "NOT VERIFIED" in got[1]


def test_huge_exponent_in_the_margins_is_refused(coarse, tmp_path, capsys, monkeypatch):
    text = _text(coarse)
    start = text.index('"inside_margin": [')
    m = re.compile(r"\d+\.\d+(?:e-?\d+)?").search(text, start)
    status, _, err = _verify_text(text[: m.start()] + "1e999" + text[m.end() :], tmp_path, capsys, monkeypatch)
    assert status == 2 and "overflows a float" in err


@pytest.mark.parametrize(
    "edit",
    [
        lambda t: t.replace("[", "[,", 1),  # an empty item
        lambda t: t.replace('"inside": [', '"inside": [[[0.0, 1.0], [0.0, 1.0]]],, [', 1),
        lambda t: t.rstrip() + " {}",  # more after the object
        lambda t: t.replace('"inside": [', '"inside": [\n', 1).replace("\n", "\n\x0b", 1),  # not JSON whitespace
    ],
)
def test_other_malformed_text_is_refused(edit, stdout_form, tmp_path, capsys, monkeypatch):
    status, out, err = _verify_text(edit(_text(stdout_form)), tmp_path, capsys, monkeypatch)
    assert status == 2 and not out and "forged.json" in err
