"""Writing and reading a paving result: one JSON with every box, or the compact form.

Run:  .venv/bin/python benchmarks/bench_paving_io.py [--eps L=0.002e-3 --eps h=0.01e-6]
          [--repo CHECKOUT] [--workers 1] [--in-process [--verify | --stdout-text]]
          [--verify-against CHECKOUT [--results DIR] [--repeats N]]

Default: the commands users run, each in its own process, on the fine query (a paving
of 320489 boxes): ``robustpiezo design`` without output (the paving alone), with
``--json -`` to stdout (redirected to a file), ``--json FILE --json-boxes inline`` and
``--json FILE`` (the compact form), then ``robustpiezo verify`` of the stdout result and
of the compact one. Prints one table: the output's size, wall time, CPU time (user +
sys) and peak RSS of each command, from the ``rusage`` the kernel returns with its exit
status (``os.wait4``: what ``/usr/bin/time -v`` reports). ``--repo`` runs the CLI of
another checkout (a "before" column); ``--workers 1`` (default) keeps the paving in one
process, so CPU and peak memory are the command's own. One run each: the machine is
shared, so wall times are loose, CPU time and memory firmer; its load is printed.

``--verify-against CHECKOUT``: ``robustpiezo verify`` of the same results (the inline
file ``--json FILE --json-boxes inline``, the stdout text ``--json -`` and the compact
form), each run by this checkout and by CHECKOUT alternately (``--repeats`` times, each
command its own process, ``PYTHONPATH`` the checkout): peak RSS and CPU side by side,
medians and ranges, and whether both printed the same report and exit status.
``--results DIR`` takes the results from DIR (``inline.json``, ``stdout.json``,
``compact.json`` with ``compact.boxes.npz``) instead of writing them first.

``--in-process``: paves once in this process, writes the result both ways with
:func:`robustpiezo.design.write_paving_result` and reads it back as ``verify`` does
(``load_result``, plus the side file; ``--verify``: also re-proves every claim), with
this process's peak RSS after each stage (``ru_maxrss`` only grows: the compact form
runs first). ``--in-process --stdout-text``: the writing of ``--json -`` alone, streamed
and as the whole text built before the streaming (CPU s, peak RSS).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _command(argv: list[str], repo: str, stdout: str | None) -> tuple[int, float, float, float]:
    """Run ``robustpiezo ARGV`` from ``repo`` (stdout to the file ``stdout`` or nowhere):
    (exit status, wall s, CPU s (user + sys), peak RSS MB) of that process."""
    t = time.perf_counter()
    with open(stdout or os.devnull, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "robustpiezo.cli", *argv], cwd=repo, stdout=out, stderr=subprocess.DEVNULL
        )
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t
    return proc.returncode, wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def cli_rows(args: argparse.Namespace, eps: list[str]) -> int:
    """The table of commands (module docstring)."""
    repo = os.path.abspath(args.repo or os.path.dirname(HERE))
    rev = subprocess.run(["git", "-C", repo, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    print(f"robustpiezo of {repo} ({rev.stdout.strip() or 'not a git checkout'}); {sys.executable}")
    design = ["design", *(x for e in eps for x in ("--eps", e)), "--workers", str(args.workers)]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        stdout_json, inline, compact = (os.path.join(d, n) for n in ("stdout.json", "inline.json", "compact.json"))
        commands = [
            ("`design` (the paving alone)", design, None, []),
            ("`design --json -` (stdout)", [*design, "--json", "-"], stdout_json, [stdout_json]),
            (
                "`design --json FILE --json-boxes inline`",
                [*design, "--json", inline, "--json-boxes", "inline"],
                None,
                [inline],
            ),
            (
                "`design --json FILE` (compact)",
                [*design, "--json", compact],
                None,
                [compact, compact[: -len(".json")] + ".boxes.npz"],
            ),
            ("`verify` of the stdout result", ["verify", stdout_json], None, []),
            ("`verify FILE` (compact)", ["verify", compact], None, []),
        ]
        for name, argv, out, files in commands:
            load = os.getloadavg()[0]
            status, wall, cpu, peak = _command(argv, repo, out)
            size = sum(os.path.getsize(f) for f in files if os.path.exists(f))
            rows.append((name, status, size, wall, cpu, peak, load))
            print(f"  {name}: exit {status}, {wall:.1f} s", flush=True)
    print()
    print("| command | exit | output | wall | CPU (user + sys) | peak RSS | load before |")
    print("|---|---|---|---|---|---|---|")
    for name, status, size, wall, cpu, peak, load in rows:
        shown = f"{size / 1e6:.1f} MB" if size else "-"
        print(f"| {name} | {status} | {shown} | {wall:.1f} s | {cpu:.1f} s | {peak:.0f} MB | {load:.1f} |")
    return 0 if all(r[1] == 0 for r in rows) else 1


def _verify_run(result: str, repo: str, out: str) -> tuple[int, float, float]:
    """``robustpiezo verify RESULT`` by the checkout ``repo`` (stdout to ``out``): (exit
    status, CPU s, peak RSS MB) of that process."""
    env = {**os.environ, "PYTHONPATH": repo}
    with open(out, "wb") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "robustpiezo.cli", "verify", result],
            cwd=repo,
            stdout=fh,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        _, status, usage = os.wait4(proc.pid, 0)
    return os.waitstatus_to_exitcode(status), usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def _median_range(xs: list[float], fmt: str) -> str:
    xs = sorted(xs)
    mid = xs[len(xs) // 2] if len(xs) % 2 else (xs[len(xs) // 2 - 1] + xs[len(xs) // 2]) / 2
    return fmt.format(mid) + ("" if len(xs) == 1 else " (" + fmt.format(xs[0]) + "-" + fmt.format(xs[-1]) + ")")


def verify_rows(args: argparse.Namespace, eps: list[str]) -> int:
    """``verify`` of the same results by this checkout and ``--verify-against`` (module docstring)."""
    new = os.path.dirname(HERE)
    old = os.path.abspath(args.verify_against)
    revs = {}
    for repo in (new, old):
        rev = subprocess.run(["git", "-C", repo, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        revs[repo] = rev.stdout.strip() or "not a git checkout"
    print(f"new: {new} ({revs[new]}); old: {old} ({revs[old]}); {sys.executable}")
    with tempfile.TemporaryDirectory() as tmp:
        d = args.results or tmp
        if not args.results:
            design = ["design", *(x for e in eps for x in ("--eps", e)), "--workers", "1"]
            for argv, stdout in (
                ([*design, "--json", os.path.join(d, "inline.json"), "--json-boxes", "inline"], None),
                ([*design, "--json", "-"], os.path.join(d, "stdout.json")),
                ([*design, "--json", os.path.join(d, "compact.json")], None),
            ):
                status, *_ = _command(argv, new, stdout)
                if status:
                    print(f"  writing failed: robustpiezo {' '.join(argv)}: exit {status}")
                    return 1
        forms = [
            ("`verify` of `--json FILE --json-boxes inline`", "inline.json", ["inline.json"]),
            ("`verify` of `--json -` (stdout text)", "stdout.json", ["stdout.json"]),
            ("`verify FILE` (compact: envelope + side file)", "compact.json", ["compact.json", "compact.boxes.npz"]),
        ]
        rows = []
        for name, result, files in forms:
            path = os.path.join(d, result)
            size = sum(os.path.getsize(os.path.join(d, f)) for f in files)
            runs: dict[str, list[tuple[int, float, float]]] = {new: [], old: []}
            reports: dict[str, set[bytes]] = {new: set(), old: set()}
            loads = []
            for _ in range(args.repeats):
                for repo in (old, new):
                    loads.append(os.getloadavg()[0])
                    out = os.path.join(tmp, "report.txt")
                    runs[repo].append(_verify_run(path, repo, out))
                    with open(out, "rb") as fh:
                        reports[repo].add(fh.read())
                    status, cpu, peak = runs[repo][-1]
                    print(f"  {name} by {revs[repo]}: exit {status}, {cpu:.1f} s CPU, {peak:.0f} MB", flush=True)
            same = len(reports[new]) == len(reports[old]) == 1 and reports[new] == reports[old]
            same = same and {r[0] for r in runs[new]} == {r[0] for r in runs[old]}
            rows.append((name, size, runs[old], runs[new], same, min(loads), max(loads)))
    print()
    print(
        f"| command | result | peak RSS old ({revs[old]}) | peak RSS new ({revs[new]}) | old/new |"
        " CPU old | CPU new | exit, same report | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, size, ro, rn, same, lo, hi in rows:
        po, pn = [r[2] for r in ro], [r[2] for r in rn]
        ratio = sorted(po)[len(po) // 2] / sorted(pn)[len(pn) // 2]
        status = ", ".join(sorted({str(r[0]) for r in rn}))
        print(
            f"| {name} | {size / 1e6:.1f} MB | {_median_range(po, '{:.0f}')} MB | {_median_range(pn, '{:.0f}')} MB |"
            f" {ratio:.1f}x | {_median_range([r[1] for r in ro], '{:.1f}')} s |"
            f" {_median_range([r[1] for r in rn], '{:.1f}')} s | {status}, {'yes' if same else 'NO'} |"
            f" {lo:.1f}-{hi:.1f} |"
        )
    return 0 if all(r[4] for r in rows) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eps", action="append", default=None, metavar="NAME=VALUE")
    ap.add_argument("--workers", type=int, default=None, help="paving processes (default: 1; --in-process: all)")
    ap.add_argument("--repo", help="the checkout whose CLI runs (default: this one)")
    ap.add_argument("--in-process", action="store_true", help="the in-process table (module docstring)")
    ap.add_argument("--verify", action="store_true", help="--in-process: also re-prove every claim of both results")
    ap.add_argument(
        "--stdout-text", action="store_true", help="--in-process: the writing of --json - alone, streamed and whole"
    )
    ap.add_argument("--verify-against", metavar="CHECKOUT", help="verify of the same results, side by side")
    ap.add_argument("--results", metavar="DIR", help="--verify-against: results already written (module docstring)")
    ap.add_argument("--repeats", type=int, default=1, help="--verify-against: runs of each command by each checkout")
    args = ap.parse_args(argv)
    eps_items = args.eps or ["L=0.002e-3", "h=0.01e-6"]
    if args.verify_against:
        return verify_rows(args, eps_items)
    if not args.in_process:
        args.workers = 1 if args.workers is None else args.workers
        return cli_rows(args, eps_items)
    return in_process(args, eps_items)


def _stdout_text(spec: object, pv: object) -> None:
    """The writing of ``--json -`` alone (the outside proofs done first), to a sink that
    counts the characters: streamed (:func:`robustpiezo.paving.storage.write_inline`),
    then the whole text built as before the streaming (the arrays as lists,
    ``make_result``, ``json.dumps``); CPU seconds and this process's peak RSS after each."""
    import json
    import math

    from robustpiezo import design, results
    from robustpiezo.paving import storage

    envelope, arrays = design.paving_result_inline_parts(spec, pv)
    print(f"outside proofs done; peak RSS {_peak_mb():.0f} MB")
    size = [0]

    def sink(text: str) -> None:
        size[0] += len(text)

    t = time.process_time()
    storage.write_inline(sink, envelope, arrays)
    print(
        f"streamed: {size[0] / 1e6:.1f} MB of text, {time.process_time() - t:.1f} s CPU; peak RSS {_peak_mb():.0f} MB"
    )
    t = time.process_time()
    payload = dict(envelope["payload"])
    for k, a in arrays.items():
        payload[k] = [m if math.isfinite(m) else None for m in a.tolist()] if k == "inside_margin" else a.tolist()
    head = {k: envelope[k] for k in ("parameters", "tolerances", "resolution", "claims")}
    text = json.dumps(results.make_result("paving", payload=payload, **head), sort_keys=True, allow_nan=False)
    print(f"whole text: {len(text) / 1e6:.1f} MB, {time.process_time() - t:.1f} s CPU; peak RSS {_peak_mb():.0f} MB")


def in_process(args: argparse.Namespace, eps_items: list[str]) -> int:
    """The in-process table (module docstring)."""
    from robustpiezo import design, results
    from robustpiezo.design import DesignSpec, VariableSpec
    from robustpiezo.errors import DepolarizationWarning
    from robustpiezo.paving import storage

    eps = dict(item.split("=", 1) for item in eps_items)
    warnings.simplefilter("ignore", DepolarizationWarning)
    spec = design.load(None)
    spec = DesignSpec(
        spec.name,
        tuple(
            VariableSpec(v.name, v.range, float(eps[v.name]) if v.name in eps else v.eps, v.choices, v.display, v.sets)
            for v in spec.variables
        ),
        spec.requirements,
        spec.tolerances,
        spec.source,
        spec.param_splits,
    )
    t = time.perf_counter()
    pv = design.solve(spec, workers=args.workers)
    print(f"paving {pv.counts} in {time.perf_counter() - t:.1f} s; peak RSS {_peak_mb():.0f} MB")
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores shared)")
    if args.stdout_text:
        _stdout_text(spec, pv)
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for form in ("side", "inline"):
            path = os.path.join(d, f"{form}.json")
            t = time.perf_counter()
            written = design.write_paving_result(spec, pv, path, boxes=form)
            t_write = time.perf_counter() - t
            peak_write = _peak_mb()
            size = sum(os.path.getsize(p) for p in written)
            t = time.perf_counter()
            data = results.load_result(path)
            side = storage.read_side_file(data, path)
            t_read = time.perf_counter() - t
            peak_read = _peak_mb()
            t_verify = None
            if args.verify:
                t = time.perf_counter()
                report = results.verify(data, where=path, arrays=None if side is None else side.arrays)
                t_verify = time.perf_counter() - t
                assert report.ok, report.problems
            rows.append((form, size, t_write, peak_write, t_read, peak_read, t_verify))
            del data, side
    print()
    head = ["form", "files", "write (proofs included)", "peak RSS after writing", "read", "peak RSS after reading"]
    print("| " + " | ".join([*head, "verify"]) + " |")
    print("|---|---|---|---|---|---|---|")
    for form, size, tw, pw, tr, pr, tv in rows:
        name = "JSON + side file (compact)" if form == "side" else "one JSON (inline)"
        shown = "-" if tv is None else f"{tv:.1f} s"
        print(f"| {name} | {size / 1e6:.1f} MB | {tw:.1f} s | {pw:.0f} MB | {tr:.2f} s | {pr:.0f} MB | {shown} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
