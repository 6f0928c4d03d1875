"""The main job's first run on a fresh machine against its second: what numba's compilation costs.

Runs ``python -m agents.evaluate`` (the README's main job, default settings)
twice in fresh processes, the first with an empty numba cache, the second
with the cache the first left, and prints both times side by side (wall and
CPU seconds of the child process) with their ratio; the target is a first
run <= 1.3x the second. The numba cache is a temporary ``NUMBA_CACHE_DIR``
made for the purpose (and removed afterwards): the checkout's own caches
(``__pycache__``) are neither read nor touched, so the first run compiles
every kernel the job calls, as a fresh clone does. ``VIVENV_CACHE_DIR`` is a
temporary folder too (a fresh machine's user cache is empty: the job reads
the committed tuning and reference histories), and each run writes its
results into a temporary ``--out``, so the checkout stays clean.

With ``--compile-stats`` each run also records numba's compile events
(``numba:compile``, top level) and prints the compile time per kernel, the
most expensive first: what the first run pays for.

``--baseline REV`` measures the commit ``REV`` too, in the same run: its
``vivenv`` and ``agents`` sources are extracted into a temporary folder and
both trees run first and second run (``REV`` first, then the working tree).

Prints; asserts nothing (the machine may be shared: the CPU seconds are the
steadier figure under load).

Run: ``python benchmarks/bench_first_run.py [--compile-stats] [--baseline REV] [-- EVALUATE ARGS]``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET = 1.3
#: Runs the job in-process with numba's compile events recorded (``--compile-stats``).
_RECORDER = """
import json, sys, time
from numba.core import event
stack, totals = [], {}
class Timer(event.Listener):
    def on_start(self, e):
        stack.append(time.perf_counter())
    def on_end(self, e):
        took = time.perf_counter() - stack.pop()
        if not stack:  # top level: nested compiles are inside their caller's time
            f = getattr(e.data.get("dispatcher"), "py_func", None)
            name = f"{f.__module__}.{f.__qualname__}" if f else "?"
            n, s = totals.get(name, (0, 0.0))
            totals[name] = (n + 1, s + took)
event.register("numba:compile", Timer())
from agents.evaluation.command import main
rc = main(sys.argv[2:])
with open(sys.argv[1], "w") as fh:
    json.dump(totals, fh)
raise SystemExit(rc)
"""


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_job(tree: Path, numba_dir: Path, user_cache: Path, out: Path, args: list[str],
            stats: Path | None) -> dict:  # fmt: skip
    """One run of the job importing ``tree``: wall and CPU seconds (and compile stats)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(numba_dir),
           "VIVENV_CACHE_DIR": str(user_cache), "MPLBACKEND": "Agg"}  # fmt: skip
    job = ["--out", str(out), *args]
    if stats is None:
        cmd = [sys.executable, "-m", "agents.evaluate", *job]
    else:
        cmd = [sys.executable, "-c", _RECORDER, str(stats), *job]
    c0, t0 = _child_cpu(), time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=out.parent, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _child_cpu() - c0
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench_first_run: the job failed on {tree}: {tail}")
    res = {"wall": wall, "cpu": cpu}
    if stats is not None:
        res["compile"] = json.loads(stats.read_text())
    return res


def first_and_second(tree: Path, args: list[str], compile_stats: bool) -> dict:
    """The job twice on ``tree``: first on an empty numba cache, then on what it left."""
    with tempfile.TemporaryDirectory(prefix="vivenv-first-run-") as tmp:
        root = Path(tmp)
        numba_dir, user_cache = root / "numba", root / "user-cache"
        numba_dir.mkdir()
        user_cache.mkdir()
        out = {}
        for which in ("first", "second"):
            stats = root / f"{which}.json" if compile_stats else None
            out[which] = run_job(tree, numba_dir, user_cache, root / which, args, stats)
        out["cache_files"] = sum(1 for _ in numba_dir.rglob("*.nbc"))
    return out


def extract(rev: str, dest: Path) -> str:
    """``vivenv`` and ``agents`` of commit ``rev`` extracted into ``dest``; the full sha."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=REPO,
                             capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        raise SystemExit(f"bench_first_run: --baseline {rev!r} is not a commit of {REPO}") from None
    data = subprocess.run(["git", "archive", sha, "vivenv", "agents"], cwd=REPO,
                          capture_output=True, check=True).stdout  # fmt: skip
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return sha


def report(label: str, res: dict, top: int) -> None:
    f, s = res["first"], res["second"]
    print(f"{label}: first run {f['wall']:.1f} s wall / {f['cpu']:.1f} s CPU, "
          f"second {s['wall']:.1f} s / {s['cpu']:.1f} s; first / second "
          f"{f['wall'] / s['wall']:.2f}x wall, {f['cpu'] / s['cpu']:.2f}x CPU "
          f"(target <= {TARGET}x); {res['cache_files']} compiled kernels cached")  # fmt: skip
    for which in ("first", "second"):
        comp = res[which].get("compile")
        if comp is None:
            continue
        total = sum(s for _, s in comp.values())
        print(f"  {which} run: {total:.1f} s in {sum(n for n, _ in comp.values())} top-level "
              f"compiles or cache loads of {len(comp)} kernels")  # fmt: skip
        for name, (n, sec) in sorted(comp.items(), key=lambda kv: -kv[1][1])[:top]:
            print(f"    {sec:6.2f} s  {n:2d}x  {name}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--compile-stats", action="store_true",
                   help="record and print numba's compile time per kernel")  # fmt: skip
    p.add_argument("--top", type=int, default=15, help="kernels listed with --compile-stats")
    p.add_argument("--baseline", metavar="REV", help="also measure this commit, in the same run")
    p.add_argument("job", nargs="*", help="arguments of agents.evaluate (after --)")
    a = p.parse_args(argv)
    print(f"python -m agents.evaluate {' '.join(a.job)} (load average "
          f"{os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs)")  # fmt: skip
    results = {}
    if a.baseline:
        with tempfile.TemporaryDirectory(prefix="vivenv-baseline-") as tmp:
            sha = extract(a.baseline, Path(tmp))
            results[f"baseline {sha[:10]}"] = first_and_second(Path(tmp), a.job, a.compile_stats)
    results["working tree"] = first_and_second(REPO, a.job, a.compile_stats)
    for label, res in results.items():
        report(label, res, a.top)
    print(json.dumps({k: {w: {m: round(v[w][m], 2) for m in ("wall", "cpu")}
                          for w in ("first", "second")} for k, v in results.items()}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
