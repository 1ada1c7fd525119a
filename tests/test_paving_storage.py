"""Compact paving results: the JSON envelope with the box arrays in an NPZ side file.

The side file is read back with numpy's own reader and its digests recomputed with
hashlib from the documented definition (SHA-256 of the little-endian float64 values in C
order), independently of the writer. Forgeries are built as a forger would: the side
file edited, the documented digests and the envelope's hash recomputed; ``verify`` must
still reject them (exit 1). A malformed side file is one line naming the file and the
field (exit 2).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from robustpiezo import cli, design, files, results
from robustpiezo.paving import storage

pytestmark = pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")

COARSE = ["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1"]
ROOT = Path(__file__).resolve().parents[1]
BOX_FIELDS = ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary")


def _digest(arr: np.ndarray) -> str:
    """The documented digest, computed here from its definition."""
    return hashlib.sha256(np.asarray(arr, dtype="<f8").tobytes(order="C")).hexdigest()


def _ref(arr: np.ndarray, name: str = "c.boxes.npz") -> dict:
    """The documented reference to an array of the side file ``name``."""
    return {"side_file": name, "shape": list(arr.shape), "dtype": "float64", "sha256": _digest(arr)}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The same coarse query written both ways: (compact JSON path, inline result)."""
    d = tmp_path_factory.mktemp("compact")
    assert cli.main([*COARSE, "--json", str(d / "c.json"), "--json-boxes", "side"]) == 0
    assert cli.main([*COARSE, "--json", str(d / "i.json"), "--json-boxes", "inline"]) == 0
    assert not (d / "i.boxes.npz").exists()
    return d / "c.json", results.load_result(d / "i.json")


def _copy(written, tmp_path):
    """A private copy of the compact pair: (envelope, arrays read with numpy, json path)."""
    src, _ = written
    env = results.load_result(src)
    with np.load(storage.side_file_path(src), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files if k != "robustpiezo.json"}
    path = tmp_path / "c.json"
    return env, arrays, path


def _save(env, arrays, path, *, rehash=True):
    """Write the pair with the project's writers; ``rehash``: the digests and the envelope's
    hash made valid again (a forger's edit); else the side file alone is replaced."""
    side = storage.side_file_path(path)
    if rehash:
        env = copy.deepcopy(env)
        for k, a in arrays.items():
            env["payload"][k] = _ref(a, side.name)
        results.write_result(path, env)
    elif not path.exists():
        results.write_result(path, env)
    storage.write_side_file(side, arrays)


def _verify(path, capsys):
    capsys.readouterr()
    status = cli.main(["verify", str(path)])
    out = capsys.readouterr()
    return status, out.out, out.err


# ------------------------------------------------------------------ the compact form
def test_side_file_holds_the_paving_exactly_and_the_envelope_the_rest(written):
    path, inline = written
    env = results.load_result(path)  # the envelope's own hash holds
    side = storage.side_file_path(path)
    assert side.name == "c.boxes.npz" and side.exists()
    assert path.stat().st_size < 20_000 < side.stat().st_size  # the envelope is small
    with np.load(side, allow_pickle=False) as npz:  # numpy's reader, not ours
        marker = json.loads(bytes(npz["robustpiezo.json"]))
        assert marker == {"format": "robustpiezo-side-file", "format_version": 1}
        for key in BOX_FIELDS:
            ref = env["payload"][key]
            arr = npz[key]
            assert arr.dtype == np.dtype("<f8") and list(arr.shape) == ref["shape"]
            assert ref["sha256"] == _digest(arr) and ref["side_file"] == "c.boxes.npz"
            # exactly the floats the inline JSON holds (JSON numbers round-trip binary64)
            assert np.array_equal(arr, np.array(inline["payload"][key], dtype=float).reshape(arr.shape))
        margin = npz["inside_margin"]
        stated = [math.inf if m is None else m for m in inline["payload"]["inside_margin"]]
        assert np.array_equal(margin, np.array(stated, dtype=float))
        proofs = [k for k in inline["payload"] if k.startswith("outside_proof_")]
        assert proofs and all(np.array_equal(npz[k], np.array(inline["payload"][k])) for k in proofs)
    # every other field is the inline result's: the same claims, spec, counts, volumes
    same = {k for k, v in env["payload"].items() if not (isinstance(v, dict) and "side_file" in v)}
    assert set(env["payload"]) == set(inline["payload"])
    assert env["claims"] == inline["claims"] and env["tolerances"] == inline["tolerances"]
    for k in same - {"elapsed_s"}:
        assert env["payload"][k] == inline["payload"][k], k


def test_compact_result_verifies_like_the_inline_one(written, capsys):
    path, _ = written
    status, out, err = _verify(path, capsys)
    assert status == 0 and "  VERIFIED" in out and not err, out + err
    assert "side file" in out and "sha256 ok" in out
    assert "6 claims: 6 hold" in out


def test_api_verify_needs_the_side_arrays(written):
    path, _ = written
    env = results.load_result(path)
    with pytest.raises(results.ResultError, match=r"payload\.inside: in the side file 'c\.boxes\.npz'"):
        results.verify(env)
    side = storage.read_side_file(env, path)
    assert side is not None and not side.mismatched
    assert results.verify(env, arrays=side.arrays).ok


# ------------------------------------------------------------------ tampered and forged
def test_side_file_edited_without_rehash_is_rejected(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    arrays["inside"] = arrays["inside"].copy()
    arrays["inside"][0, 0, 1] = np.nextafter(arrays["inside"][0, 0, 1], 1.0)  # one ulp wider
    _save(env, arrays, path, rehash=False)
    status, out, err = _verify(path, capsys)
    assert status == 1 and "sha256 MISMATCH for inside" in out and "NOT VERIFIED" in out and not err, out + err


def test_outside_boxes_forged_into_inside_with_the_documented_hash_are_refuted(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    p = env["payload"]
    moved = arrays["outside"][:50]
    arrays["inside"] = np.concatenate([arrays["inside"], moved])
    arrays["outside"] = arrays["outside"][50:]
    arrays["inside_margin"] = np.concatenate([arrays["inside_margin"], np.full(50, 0.1)])
    # every derived number made consistent, as a careful forger would
    vol = lambda a: math.fsum(np.prod(a[:, :, 1] - a[:, :, 0], axis=1))  # noqa: E731
    p["counts"] = {k: int(arrays[k].shape[0]) for k in ("inside", "boundary", "outside")}
    p["inside_volume"], p["outside_volume"] = vol(arrays["inside"]), vol(arrays["outside"])
    keep = {a.tobytes() for a in arrays["outside"]}
    for k in [k for k in arrays if k.startswith("outside_proof_")]:
        d = arrays["inside"].shape[1]
        arrays[k] = np.array([r for r in arrays[k] if np.ascontiguousarray(r[:d]).tobytes() in keep])
    _save(env, arrays, path)
    status, out, err = _verify(path, capsys)
    assert status == 1 and "content hash: ok" in out and "sha256 ok" in out, out + err
    assert "REFUTED" in out and "payload.inside" in out and not err, out + err


def test_forged_counts_against_the_side_arrays_are_rejected(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    arrays["boundary"] = arrays["boundary"][:-10]  # boxes dropped, counts left as they were
    _save(env, arrays, path)
    status, out, _ = _verify(path, capsys)
    assert status == 1 and "payload.counts" in out and "REJECTED" in out, out


# ------------------------------------------------------------------ malformed side files: exit 2
def _exit2(path, capsys, *needles):
    status, out, err = _verify(path, capsys)
    assert status == 2 and not out and len(err.strip().splitlines()) == 1, out + err
    for n in needles:
        assert n in err, err
    return err


def test_missing_side_file(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    storage.side_file_path(path).unlink()
    _exit2(path, capsys, "c.boxes.npz", "side file not found", "payload.")


def test_truncated_side_file(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    side = storage.side_file_path(path)
    side.write_bytes(side.read_bytes()[: side.stat().st_size // 2])
    _exit2(path, capsys, "c.boxes.npz", "truncated")


@pytest.mark.parametrize("kind", ["plain-npz", "text"])
def test_foreign_side_file(kind, written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    side = storage.side_file_path(path)
    if kind == "plain-npz":
        np.savez(side, **arrays)  # the right arrays, but not a robustpiezo side file
        _exit2(path, capsys, "c.boxes.npz", "foreign")
    else:
        side.write_text("inside,boundary\n1,2\n")
        _exit2(path, capsys, "c.boxes.npz", "not a side file")


def test_side_array_of_the_wrong_shape(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    arrays["boundary"] = arrays["boundary"][:-1]
    _save(env, arrays, path, rehash=False)  # the envelope still records the old shape
    _exit2(path, capsys, "c.boxes.npz", "'boundary'", "shape")


def test_side_array_of_the_wrong_dtype(written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    side = storage.side_file_path(path)
    with zipfile.ZipFile(side, "w") as zf:  # the writer only writes float64: build it by hand
        zf.writestr("robustpiezo.json", json.dumps({"format": "robustpiezo-side-file", "format_version": 1}))
        for k, a in arrays.items():
            with zf.open(k + ".npy", "w") as fh:
                np.lib.format.write_array(fh, a.astype(np.float32) if k == "outside" else a)
    _exit2(path, capsys, "c.boxes.npz", "'outside'", "dtype float32")


@pytest.mark.parametrize(
    ("marker", "needle"),
    [("[" * 2040 + "]" * 2040, "not JSON"), ('{"format": "robustpiezo-side-file", "format": 1}', "repeated")],
)
def test_side_file_marker_nested_deeply_or_with_a_repeated_key(marker, needle, written, tmp_path, capsys):
    # a 4 kB marker nested 2040 deep made json.loads raise RecursionError: a traceback
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    side = storage.side_file_path(path)
    with zipfile.ZipFile(side, "w") as zf:
        zf.writestr("robustpiezo.json", marker)
        for k, a in arrays.items():
            with zf.open(k + ".npy", "w") as fh:
                np.lib.format.write_array(fh, a)
    _exit2(path, capsys, "c.boxes.npz", "robustpiezo.json", needle)


@pytest.mark.parametrize("key", ["inside", "inside_margin"])
def test_nan_in_a_side_array(key, written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    arrays[key] = arrays[key].copy()
    arrays[key].reshape(-1)[3] = np.nan
    env["payload"][key] = _ref(arrays[key])
    results.write_result(path, env)  # digests valid: only the NaN is wrong
    side = storage.side_file_path(path)
    with zipfile.ZipFile(side, "w") as zf:  # our writer refuses NaN: build it by hand
        zf.writestr("robustpiezo.json", json.dumps({"format": "robustpiezo-side-file", "format_version": 1}))
        for k, a in arrays.items():
            with zf.open(k + ".npy", "w") as fh:
                np.lib.format.write_array(fh, a)
    _exit2(path, capsys, "c.boxes.npz", f"'{key}'", "NaN")
    with pytest.raises(ValueError, match=f"payload.{key} holds NaN"):
        storage.side_references({key: arrays[key]}, "x.npz")


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ({"side_file": "../elsewhere.npz"}, "plain file name"),
        ({"side_file": "/etc/passwd"}, "plain file name"),
        ({"dtype": "float32"}, "dtype"),
        ({"shape": [3, 2]}, "shape"),
        ({"sha256": "abc"}, "sha256"),
        ({"extra": 1}, "keys"),
    ],
)
def test_malformed_reference(edit, needle, written, tmp_path, capsys):
    env, arrays, path = _copy(written, tmp_path)
    _save(env, arrays, path)
    env = results.load_result(path)
    env["payload"]["outside"].update(edit)
    results.write_result(path, env)
    _exit2(path, capsys, "payload.outside", needle)


# ------------------------------------------------------------------ writing: choice, refusals, all or none
def test_auto_picks_the_side_file_above_the_threshold(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(storage, "SIDE_THRESHOLD", 10)
    assert cli.main([*COARSE, "--json", str(tmp_path / "a.json")]) == 0
    assert "side_file" in results.load_result(tmp_path / "a.json")["payload"]["inside"]
    monkeypatch.setattr(storage, "SIDE_THRESHOLD", 10**9)
    assert cli.main([*COARSE, "--json", str(tmp_path / "b.json")]) == 0
    assert isinstance(results.load_result(tmp_path / "b.json")["payload"]["inside"], list)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.boxes.npz", "a.json", "b.json"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--json", "-", "--json-boxes", "side"], "a side file cannot go to stdout"),
        (["--json-boxes", "side"], "needs --json FILE"),
    ],
)
def test_side_option_without_a_file_is_refused(argv, needle, capsys):
    assert cli.main([*COARSE, *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "--json-boxes" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("obstacle", ["directory", "fifo"])
def test_unwritable_side_path_is_refused_before_the_paving(obstacle, tmp_path, monkeypatch, capsys):
    side = tmp_path / "r.boxes.npz"
    if obstacle == "directory":
        side.mkdir()
    else:
        os.mkfifo(side)
    monkeypatch.setattr(design, "solve", lambda *a, **k: pytest.fail("paved before refusing the output"))
    assert cli.main([*COARSE, "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "--json side file" in err and "r.boxes.npz" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.boxes.npz"]


def test_missing_output_directory_is_refused_before_the_paving(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(design, "solve", lambda *a, **k: pytest.fail("paved before refusing the output"))
    assert cli.main([*COARSE, "--json", str(tmp_path / "no" / "r.json"), "--json-boxes", "side"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "r.json" in err


def test_a_failing_side_file_leaves_both_old_files(tmp_path, monkeypatch, capsys):
    path = tmp_path / "r.json"
    path.write_text("old json")
    storage.side_file_path(path).write_bytes(b"old side")

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    def failing(side, arrays, progress=None):  # fails halfway through the array data
        def write(fh):
            fh.write(b"PK partial")
            broken()

        return files.write_stream(side, write)

    monkeypatch.setattr(storage, "write_side_file", failing)
    assert cli.main([*COARSE, "--json", str(path), "--json-boxes", "side"]) == 2
    err = capsys.readouterr().err
    assert "r.boxes.npz" in err and "disk full" in err
    assert path.read_text() == "old json" and storage.side_file_path(path).read_bytes() == b"old side"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.boxes.npz", "r.json"]  # no temporary left


def test_write_stream_in_a_transaction_is_all_or_none(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.bin"
    a.write_text("old a")
    with files.transaction():
        files.write_text(a, "new a")
        files.write_stream(b, lambda fh: [fh.write(bytes([i]) * 1000) for i in range(10)])
        assert a.read_text() == "old a" and not b.exists()  # nothing before the end
    assert a.read_text() == "new a" and b.read_bytes() == b"".join(bytes([i]) * 1000 for i in range(10))
    with pytest.raises(RuntimeError, match="halfway"), files.transaction():
        files.write_text(a, "newer a")
        files.write_stream(b, lambda fh: (fh.write(b"x"), (_ for _ in ()).throw(RuntimeError("halfway"))))
    assert a.read_text() == "new a" and b.read_bytes()[:1] == b"\x00"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def _read_only_directory(tmp_path):
    """A directory this process may not write into: a 0555 one, or for root (who may write
    there) a read-only file system such as /proc/sys; None if there is none."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if not os.access(ro, os.W_OK):
        return ro
    ro.chmod(0o755)
    for d in ("/proc/sys", "/sys/fs/cgroup"):
        if os.path.isdir(d) and not os.access(d, os.W_OK):
            return Path(d)
    return None


def test_read_only_output_directory_is_refused_before_the_paving(tmp_path, monkeypatch, capsys):
    ro = _read_only_directory(tmp_path)
    if ro is None:
        pytest.skip("no directory here that this process may not write into")
    monkeypatch.setattr(design, "solve", lambda *a, **k: pytest.fail("paved before refusing the output"))
    try:
        assert cli.main([*COARSE, "--json", str(ro / "r.json")]) == 2
    finally:
        if ro.is_relative_to(tmp_path):
            ro.chmod(0o755)
    err = capsys.readouterr().err
    assert "is not writable" in err and "r.json" in err and len(err.strip().splitlines()) == 1
    assert not (ro / "r.json").exists() and not (ro / "r.boxes.npz").exists()


def test_a_json_written_through_a_symlink_has_its_side_file_next_to_the_target(tmp_path, capsys):
    real = tmp_path / "store"
    real.mkdir()
    (real / "target.json").write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real / "target.json")
    assert cli.main([*COARSE, "--json", str(link), "--json-boxes", "side"]) == 0
    assert link.is_symlink() and (real / "target.boxes.npz").exists() and not (tmp_path / "link.boxes.npz").exists()
    for path in (link, real / "target.json"):  # verify finds it by either name
        status, out, err = _verify(path, capsys)
        assert status == 0 and "target.boxes.npz" in out and "VERIFIED" in out, out + err


# ------------------------------------------------------------------ the inline form, streamed
def _coarse_spec() -> design.DesignSpec:
    """The default query at COARSE's resolution, as the API builds it."""
    spec = design.load(None)
    eps = {"L": 0.4e-3, "h": 2e-6}
    variables = tuple(
        design.VariableSpec(v.name, v.range, eps.get(v.name, v.eps), v.choices, v.display, v.sets)
        for v in spec.variables
    )
    return design.DesignSpec(spec.name, variables, spec.requirements, spec.tolerances, spec.source, spec.param_splits)


def _whole(envelope: dict, arrays: dict) -> dict:
    """The envelope with the arrays as the lists the inline form stores, built as
    ``make_result`` builds a payload (no streaming), and its content hash."""
    full = copy.deepcopy(envelope)
    for key, a in arrays.items():
        if key == "inside_margin":
            full["payload"][key] = [m if math.isfinite(m) else None for m in a.tolist()]
        else:
            full["payload"][key] = results.jsonable(a, key)
    full["sha256"] = results.content_hash(full)
    return full


@pytest.mark.parametrize("indent", [None, 1, 2])
def test_streamed_inline_text_is_json_dumps_of_the_whole_envelope(indent, monkeypatch):
    monkeypatch.setattr(storage, "INLINE_ROWS", 7)  # many chunks, a short last one
    rng = np.random.default_rng(3)
    lo = rng.normal(size=(50, 2)) * np.array([1e-3, 1e-6])
    inside = np.stack([lo, lo + rng.random((50, 2)) * 1e-7], axis=-1)
    inside[0, 0] = [-0.0, 5e-324]  # a negative zero and a subnormal keep their text
    outside = inside[:9].copy()
    outside[3, 1, 1] = np.inf  # stored as the string "inf" (the generic path of jsonable)
    margin = np.where(rng.random(50) < 0.2, np.inf, rng.random(50))
    arrays = {
        "inside": inside,
        "boundary": inside[:0],  # empty: []
        "outside": outside,
        "inside_margin": margin,  # inf: null
        "outside_proof_0": np.concatenate([inside[:23], inside[:23, :1]], axis=1),
    }
    envelope = results.make_result(
        "paving",
        parameters={"L": "20e-3"},
        tolerances={"d31a": ("-352e-12", "-288e-12")},
        payload={"counts": {"inside": 50}, "nominal_inside": None, "zeta": "after the arrays"},
    )
    pieces: list[str] = []
    digest = storage.write_inline(pieces.append, envelope, arrays, indent=indent)
    whole = _whole(envelope, arrays)
    assert digest == whole["sha256"]
    assert "".join(pieces) == json.dumps(whole, sort_keys=True, allow_nan=False, indent=indent)
    assert len(pieces) > 15  # written in pieces, not built whole


def test_streamed_inline_refuses_nan_before_the_first_byte():
    envelope = results.make_result("paving", parameters={}, tolerances={}, payload={})
    good = np.array([[[1.0, 2.0]]])
    pieces: list[str] = []
    with pytest.raises(ValueError, match=r"payload\.boundary holds NaN"):
        storage.write_inline(pieces.append, envelope, {"inside": good, "boundary": np.array([[[np.nan, 1.0]]])})
    assert pieces == []


@pytest.mark.parametrize("indent", [None, 1])
def test_paving_streamed_is_the_text_of_paving_result(indent, monkeypatch):
    """The stdout text (indent None) and the inline file's (indent 1, ``write_result``) are
    those of the whole ``paving_result``, with its hash."""
    monkeypatch.setattr(storage, "INLINE_ROWS", 100)
    spec = _coarse_spec()
    pv = design.solve(spec, workers=1)
    envelope, arrays = design.paving_result_inline_parts(spec, pv)
    out = io.StringIO()
    digest = design.write_paving_json(out.write, envelope, arrays, indent=indent)
    ref = design.paving_result(spec, pv)
    ref["created"] = envelope["created"]  # built a moment later: the same second or not
    ref["sha256"] = results.content_hash(ref)
    assert digest == ref["sha256"]
    assert out.getvalue() == json.dumps(ref, sort_keys=True, allow_nan=False, indent=indent) + "\n"


def test_json_to_stdout_verifies(tmp_path, capsys):
    assert cli.main([*COARSE, "--json", "-"]) == 0
    text = capsys.readouterr().out
    data = json.loads(text)  # nothing but the JSON on stdout
    assert text == json.dumps(data, sort_keys=True, allow_nan=False) + "\n"
    assert isinstance(data["payload"]["inside"], list) and data["sha256"] == results.content_hash(data)
    (tmp_path / "s.json").write_text(text)
    status, out, err = _verify(tmp_path / "s.json", capsys)
    assert status == 0 and "  VERIFIED" in out and "6 claims: 6 hold" in out, out + err


def test_closed_stdout_is_refused_before_the_paving(monkeypatch, capsys):
    monkeypatch.setattr(design, "solve", lambda *a, **k: pytest.fail("paved before refusing the output"))
    monkeypatch.setattr(sys, "stdout", None)  # what Python sets when started with >&-
    assert cli.main([*COARSE, "--json", "-"]) == 2
    err = capsys.readouterr().err
    assert "--json = '-': stdout is closed" in err and len(err.strip().splitlines()) == 1


def test_a_reader_that_goes_away_is_one_line(tmp_path):
    """``design --json - | head -c 100``: exit 2, one line saying the JSON is incomplete."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "robustpiezo.cli", *COARSE, "--json", "-"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert len(proc.stdout.read(100)) == 100
        proc.stdout.close()  # the reader goes away after 100 of ~480 kB
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=300) == 2
    finally:
        proc.kill()
        proc.wait()
    last = err.strip().splitlines()[-1]
    assert last == (
        "robustpiezo design: error: --json -: stdout was closed by its reader (broken pipe); "
        "the JSON it got is incomplete"
    )
    assert "Traceback" not in err and "Exception ignored" not in err


@pytest.mark.parametrize("command", ["design", "verify"])
def test_progress_with_stderr_closed_does_not_crash(command, tmp_path):
    """``--progress 2>&-``: the command runs, stdout holds only its own output."""
    if command == "design":
        argv = [*COARSE, "--json", "-", "--progress"]
    else:
        path = tmp_path / "c.json"
        assert cli.main([*COARSE, "--json", str(path), "--json-boxes", "side"]) == 0
        argv = ["verify", str(path), "--progress"]
    proc = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", *argv],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=None,
        pass_fds=(),
        preexec_fn=lambda: os.close(2),  # the child starts with fd 2 closed, as after 2>&-
        timeout=300,
        check=False,
    )
    out = proc.stdout.decode()
    assert proc.returncode == 0 and "\r" not in out and "about" not in out
    if command == "design":
        assert json.loads(out)["kind"] == "paving"
    else:
        assert out.rstrip().endswith("VERIFIED")


@pytest.mark.parametrize("option", ["--npz", "--plot"])
def test_an_unwritable_output_beside_stdout_is_refused_before_the_paving(option, tmp_path, monkeypatch, capsys):
    """``--json -`` is streamed after the files are written: the files are still checked first."""
    monkeypatch.setattr(design, "solve", lambda *a, **k: pytest.fail("paved before refusing the output"))
    assert cli.main([*COARSE, "--json", "-", option, str(tmp_path / "no" / "out.png")]) == 2
    out = capsys.readouterr()
    assert out.out == "" and f"{option} = " in out.err and "does not exist" in out.err
    assert len(out.err.strip().splitlines()) == 1


def test_an_output_failing_at_the_end_leaves_stdout_empty(tmp_path, monkeypatch, capsys):
    """The files are written (all or none) before the first byte goes to stdout: a failed
    file leaves no half a result anywhere."""
    from robustpiezo import files as files_module

    def full(*args, **kwargs):
        raise files_module.OutputError("out.npz: not written (disk full); the previous file, if any, is unchanged")

    monkeypatch.setattr(files_module, "_write_temporary", full)
    assert cli.main([*COARSE, "--json", "-", "--npz", str(tmp_path / "out.npz")]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "disk full" in out.err and not any(tmp_path.iterdir())


@pytest.mark.parametrize("where", ["inside", "inside_volume"])
def test_streamed_inline_read_refuses_a_literal_no_float_holds(where, tmp_path, capsys):
    # verify reads an inline paving piece by piece: 1e-400 in a box array or in the
    # envelope was read as 0.0 there, where the whole-text reader refuses it
    spec = _coarse_spec()
    path = tmp_path / "p.json"
    design.write_paving_result(spec, design.solve(spec), path, boxes="inline")
    text = path.read_text()
    key = f'"{where}": [' if where == "inside" else f'"{where}": '  # (the box array, not counts.inside)
    at = text.index(key) + len(key)
    if where == "inside":
        at = text.index("0.", at)
    end = at
    while text[end] in "0123456789.e-":
        end += 1
    path.write_text(text[:at] + "1e-400" + text[end:])
    status, out, err = _verify(path, capsys)
    assert status == 2 and not out and "'1e-400'" in err and "underflows" in err and f'"{where}"' in err, out + err
