"""``robustpiezo verify``: the leftovers of the session-5 forgery review (issue 11).

Each test forges with the project's own writers and re-hashes (the hash is documented),
or crafts a hostile side file; each failed before its fix:

* the dynamics settings are checked against enclosures verify derives from the declared
  box itself, never against a ``given`` enclosure the file widened;
* ``--max-evaluations`` bounds every stage of a claim's proof, the enclosure engine's
  included (counted evaluations, not wall time);
* a tolerance front's requirement may not narrow a declared tolerance, and an empty
  front is not a complete result;
* a format-1 UNPROVED verdict says what was done;
* a side file whose arrays declare more than the memory budget is refused before any
  allocation (peak RSS measured in a subprocess).
"""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

from robustpiezo import results
from robustpiezo.paving import storage

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ side-file memory
def _zero_bomb(path: Path, shape: tuple[int, int, int]) -> dict:
    """A side file whose ``inside`` member really holds ``shape`` zeros (deflated at level 9:
    about 1/1000 of its size), written and hashed piece by piece; its envelope reference."""
    nbytes = 8 * shape[0] * shape[1] * shape[2]
    digest = hashlib.sha256()
    piece = bytes(1 << 22)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        zf.writestr("robustpiezo.json", json.dumps({"format": storage.SIDE_FORMAT, "format_version": 1}))
        with zf.open("inside.npy", "w", force_zip64=True) as member:
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
            member.write(header.getvalue())
            for start in range(0, nbytes, len(piece)):
                chunk = piece[: min(len(piece), nbytes - start)]
                member.write(chunk)
                digest.update(chunk)
    return {"side_file": path.name, "shape": list(shape), "dtype": "float64", "sha256": digest.hexdigest()}


_CHILD = """
import json, resource, sys
from robustpiezo import inputs
from robustpiezo.paving import storage
inputs.MEMORY_BUDGET_BYTES = int(sys.argv[1])
result = {"payload": {"inside": json.loads(sys.argv[2])}}
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    side = storage.read_side_file(result, sys.argv[3])
    outcome = "read %d bytes" % side.arrays["inside"].nbytes
except storage.SideFileError as exc:
    outcome = "refused: %s" % exc
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"grew": (after - before) * 1024, "outcome": outcome}))
"""


def _read_in_child(budget: int, ref: dict, json_path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(budget), json.dumps(ref), str(json_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout)


def test_side_file_bomb_beyond_the_memory_budget_is_refused_before_allocating(tmp_path):
    # 64 MB of zeros in a ~65 kB file: a genuine deflate bomb (its data are exactly what
    # the envelope declares, digest included), 1000 times its size
    shape = (1 << 21, 2, 2)
    ref = _zero_bomb(tmp_path / "r.boxes.npz", shape)
    assert (tmp_path / "r.boxes.npz").stat().st_size < 2**20
    refused = _read_in_child(16 * 2**20, ref, tmp_path / "r.json")
    assert refused["outcome"].startswith("refused"), refused
    for fragment in ("'inside'", str(2**26), str(16 * 2**20), "memory budget"):
        assert fragment in refused["outcome"], refused
    assert refused["grew"] < 16 * 2**20, refused
    # the control: within the budget the same file is read, and the measurement sees the
    # 64 MB buffer (so the refusal above is not an artefact of how memory is measured)
    read = _read_in_child(2**31, ref, tmp_path / "r.json")
    assert read["outcome"] == f"read {2**26} bytes", read
    assert read["grew"] > 48 * 2**20, read
    assert read["grew"] < 64 * 2**20 + 48 * 2**20, read  # one buffer, no decompressed copy
