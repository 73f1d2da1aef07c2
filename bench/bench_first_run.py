"""Benchmark: a newcomer's first run -- a fresh clone, an empty HOME, no caches, ``make demo``.

For each of ``--runs`` fresh clones of this repository's HEAD (each in its own temporary
directory, with its own empty ``HOME``: no pip cache, no plan or zone cache, no numba
cache in the clone): ``make install`` (the venv from PyPI, then ``sommer-twin warm``),
timed, then ``make demo``, which says when the first state came and when
the twin started stepping (s after its start), and ends ``done`` or ``FAILED``.

The baseline, measured in the same run on the last clone: the same demo with the caches
``make`` filled removed again (the numba cache files in the clone, the plan and zone
cache in its HOME) -- what a first demo cost before ``make`` warmed them.  Goal: the first
state within 5 s and stepping within 10 s of the demo's start, once ``make`` has finished.

Figures only, no assertions.  Each clone's demo runs on its own ROS domain (180 + run).

    .venv/bin/python bench/bench_first_run.py [--runs 3] [--keep]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FIRST = re.compile(r"first state from the twin ([\d.]+) s after the start")
STEPPING = re.compile(r"the twin is stepping ([\d.]+) s after the start")


def _env(home: Path, domain: int) -> dict:
    keep = {k: v for k, v in os.environ.items() if k in ("PATH", "LANG", "LC_ALL", "TERM")}
    return dict(keep, HOME=str(home), ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_LOG_DIR=str(home / "roslog"))


def _demo(clone: Path, env: dict) -> dict:
    t0 = time.monotonic()
    # the newcomer's own command (the install is done: make runs the demo alone), on the
    # environment's ROS_DOMAIN_ID
    proc = subprocess.run(["make", "demo"], cwd=clone, env=env, capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    first, stepping = FIRST.search(out), STEPPING.search(out)
    return {"rc": proc.returncode, "wall": time.monotonic() - t0, "done": "sommer_twin demo: done" in out,
            "first": float(first.group(1)) if first else None,
            "stepping": float(stepping.group(1)) if stepping else None,
            "tail": "\n".join(out.splitlines()[-6:])}


def _cold(clone: Path, home: Path) -> None:
    """Remove what make's warm step filled: numba's cache in the clone, the plan and zone caches."""
    for f in (clone / "sommer_twin").rglob("*"):
        if f.suffix in (".nbi", ".nbc"):
            f.unlink()
    shutil.rmtree(home / ".cache" / "sommer_twin", ignore_errors=True)


def _fmt(x) -> str:
    return "   -  " if x is None else f"{x:5.1f}s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="fresh clones, each with make demo (default 3)")
    ap.add_argument("--keep", action="store_true", help="keep the clones (their paths are printed)")
    args = ap.parse_args(argv)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    print(f"a newcomer's first run of {head}: fresh clone, empty HOME, make install, then the demo")
    rows, last = [], None
    for run in range(1, args.runs + 1):
        work = Path(tempfile.mkdtemp(prefix=f"first_run_{run}_"))
        clone, home = work / "sommer_twin", work / "home"
        home.mkdir()
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        env = _env(home, 180 + run)
        t0 = time.monotonic()
        make = subprocess.run(["make", "install"], cwd=clone, env=env, capture_output=True, text=True, timeout=1800)
        make_s = time.monotonic() - t0
        warm = [line for line in make.stdout.splitlines() if line.startswith("sommer_twin: warm in")]
        demo = _demo(clone, env) if make.returncode == 0 else {"rc": None, "done": False, "first": None,
                                                               "stepping": None, "wall": 0.0,
                                                               "tail": make.stderr[-1500:]}
        rows.append((run, make.returncode, make_s, warm[0] if warm else "", demo))
        print(f"  run {run}: make install {make_s:5.0f} s (rc {make.returncode}; {warm[0] if warm else 'no warm line'}); "
              f"demo {'done' if demo['done'] else 'FAILED'} in {demo['wall']:.0f} s, first state {_fmt(demo['first'])}, "
              f"stepping {_fmt(demo['stepping'])}")
        if not demo["done"]:
            print("    " + demo["tail"].replace("\n", "\n    "))
        last = (clone, home, env, work)
        if not args.keep and run < args.runs:
            shutil.rmtree(work, ignore_errors=True)
    clone, home, env, work = last
    _cold(clone, home)
    cold = _demo(clone, env)
    warm_demos = [r[4] for r in rows if r[4]["done"]]
    print(f"baseline, the last clone with make's caches removed again: demo {'done' if cold['done'] else 'FAILED'} in "
          f"{cold['wall']:.0f} s, first state {_fmt(cold['first'])}, stepping {_fmt(cold['stepping'])}")
    if warm_demos and cold["stepping"] and all(d["stepping"] for d in warm_demos):
        best = min(d["stepping"] for d in warm_demos)
        print(f"  stepping after make's warm step: {best:.1f} s at best, {max(d['stepping'] for d in warm_demos):.1f} s "
              f"at worst -- {cold['stepping'] / best:.1f}x sooner than cold (goal: first state <= 5 s, stepping <= 10 s)")
    done = sum(1 for r in rows if r[4]["done"])
    print(f"{done} of {len(rows)} fresh clones ran make demo to done")
    if args.keep:
        print(f"  kept: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
