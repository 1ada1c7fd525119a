"""How far ``robustpiezo design --max-seconds S`` runs past S, and how long Ctrl-C takes.

Run:  .venv/bin/python benchmarks/bench_deadline.py [--repo OLD_CHECKOUT] [--splits s11a=64,d31a=64]
          [--max-seconds 2] [--workers 1] [--repeats 3] [--sigint-after 3]

The query: the embedded default design spec of ``robustpiezo design`` with its uncertain
box cut into many sub-boxes (``paving.param_splits``, default 64 x 64 = 4096 pieces),
which makes every box of a level cost one model row per sub-box. For this checkout and
(``--repo``) another one, side by side in alternation, each run its own process:

- ``design SPEC --max-seconds S``: the overshoot, the paving's own elapsed time (the
  ``PARTIAL: time limit S s; T s`` line) minus S, and the command's wall time;
- ``design SPEC`` with SIGINT sent ``--sigint-after`` seconds after the start: the time
  from the signal to the command's exit.

Prints one table: median [min, max] of ``--repeats`` runs per column, and the ratio
old/new of the medians. The machine may be shared: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _spec(splits: str) -> str:
    """The default design spec with ``param_splits`` replaced (a temporary TOML file)."""
    with open(os.path.join(ROOT, "robustpiezo", "data", "default_design.toml")) as fh:
        text = fh.read()
    pairs = ", ".join(f"{k.strip()} = {int(v)}" for k, _, v in (s.partition("=") for s in splits.split(",")))
    new, n = re.subn(r"param_splits = \{[^}]*\}", f"param_splits = {{ {pairs} }}", text)
    if n != 1:
        raise SystemExit("bench_deadline: no param_splits line in the default spec")
    fd, path = tempfile.mkstemp(suffix=".toml", prefix="bench_deadline_")
    with os.fdopen(fd, "w") as fh:
        fh.write(new)
    return path


def _command(repo: str, *args: str) -> tuple[list[str], dict[str, str]]:
    """The CLI of checkout ``repo`` (run in it: ``python -c`` puts the working directory
    first on the path, before PYTHONPATH)."""
    env = dict(os.environ, PYTHONPATH=repo)
    code = "import sys; from robustpiezo.cli import main; sys.exit(main())"
    return [sys.executable, "-c", code, *args], env


def _limited(repo: str, spec: str, seconds: float, workers: int) -> tuple[float, float]:
    """(overshoot of the paving's elapsed time over the limit, command wall time), s."""
    _check_checkout(repo)
    argv, env = _command(repo, "design", spec, "--max-seconds", str(seconds), "--workers", str(workers))
    t = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=repo, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    m = re.search(r"PARTIAL: time limit [^;]*; ([0-9.]+) s", done.stdout)
    if m is None:
        raise SystemExit(f"bench_deadline: no time-limit line from {repo}:\n{done.stdout}\n{done.stderr}")
    return float(m.group(1)) - seconds, wall


def _check_checkout(repo: str) -> None:
    """Refuse a checkout whose CLI would not be its own robustpiezo."""
    argv, env = _command(repo, "--version")
    argv[2] = "import robustpiezo; print(robustpiezo.__file__)"
    where = subprocess.run(argv[:3], env=env, cwd=repo, capture_output=True, text=True, check=True).stdout.strip()
    if not os.path.realpath(where).startswith(os.path.realpath(repo) + os.sep):
        raise SystemExit(f"bench_deadline: {repo} runs robustpiezo from {where}")


def _interrupted(repo: str, spec: str, after: float, workers: int) -> float:
    """Seconds from SIGINT (sent ``after`` s after the start) to the command's exit."""
    argv, env = _command(repo, "design", spec, "--workers", str(workers))
    proc = subprocess.Popen(argv, env=env, cwd=repo, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(after)
    if proc.poll() is not None:
        raise SystemExit(f"bench_deadline: {repo} ended before the signal; raise --splits or lower --sigint-after")
    t = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=600)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return time.perf_counter() - t


def _cell(xs: list[float]) -> str:
    return f"{statistics.median(xs):6.2f} [{min(xs):.2f}, {max(xs):.2f}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", help="another checkout to compare with (run with PYTHONPATH=REPO)")
    ap.add_argument("--splits", default="s11a=64,d31a=64", help="param_splits of the query, NAME=N,...")
    ap.add_argument("--max-seconds", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sigint-after", type=float, default=3.0, help="seconds after the start (0: no Ctrl-C runs)")
    args = ap.parse_args()
    spec = _spec(args.splits)
    repos = [("new", ROOT)] + ([("old", os.path.abspath(args.repo))] if args.repo else [])
    over: dict[str, list[float]] = {k: [] for k, _ in repos}
    wall: dict[str, list[float]] = {k: [] for k, _ in repos}
    sigint: dict[str, list[float]] = {k: [] for k, _ in repos}
    try:
        for _ in range(args.repeats):
            for key, repo in repos:  # alternated: a load change hits both
                o, w = _limited(repo, spec, args.max_seconds, args.workers)
                over[key].append(o)
                wall[key].append(w)
                if args.sigint_after > 0:
                    sigint[key].append(_interrupted(repo, spec, args.sigint_after, args.workers))
    finally:
        os.unlink(spec)
    print(
        f"robustpiezo design, default spec, param_splits {args.splits}, --max-seconds {args.max_seconds}, "
        f"--workers {args.workers}; {args.repeats} runs each, median [min, max] s; load {os.getloadavg()[0]:.1f}"
    )
    cols = [("overshoot (paving elapsed - limit)", over), ("command wall", wall)]
    if args.sigint_after > 0:
        cols.append((f"SIGINT at {args.sigint_after:g} s -> exit", sigint))
    print(
        f"{'':38s}"
        + "".join(f"{key + ' (' + repo + ')':>34s}" for key, repo in repos)
        + ("  old/new" if args.repo else "")
    )
    for name, data in cols:
        row = f"{name:38s}" + "".join(f"{_cell(data[key]):>34s}" for key, _ in repos)
        if args.repo:
            row += f"  {statistics.median(data['old']) / max(statistics.median(data['new']), 1e-9):6.1f}x"
        print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
