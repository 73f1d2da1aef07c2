"""Benchmark: time to the first stable full draw of the replayed sample bags in Rerun's web viewer.

For each sample bag this writes recordings with :func:`sommer_twin.viz.replay.replay`,
serves each one with ``rerun --serve-web`` on free loopback ports, opens the web viewer
in headless Chromium through Playwright (``bench_viewer.js`` beside this file) and
measures, from the navigation's start, when the page's screenshot last changed before
it stayed the same for 3 s (the first stable full draw), and the CPU time the
browser's processes spent until then.  It saves the last screenshot of each recording
(look at them: the whole time range, the labels, the capture panel) and prints a table
with ratios against baselines measured in the same run:

``viewer``  the blueprint alone, no data: what the web viewer costs by itself
``full``    every sample (``replay(max_points=None)``): the baseline the ratios are against
``new``     the replay as shipped: each plotted series a min/max envelope of <= 4000 points
``old``     with ``--baseline-rev REV``: the recordings of that git revision's replay
            (e.g. the one before the views were fixed), run from a ``git archive`` of it
``--rrd``   any further recordings

Runs are interleaved (``--repeat`` rounds over every recording) and medians printed, with
the load average before and after: on a shared machine the wall times move with the
load, the CPU times much less.  Figures only, no assertions; never a timed test.

Needs Chromium (Debian: ``apt-get install chromium``), Node.js, and playwright-core in a
scratch directory (``mkdir /tmp/pw && cd /tmp/pw && npm install playwright-core``), given
with ``--playwright DIR`` or ``PLAYWRIGHT_DIR``:

    PYTHONPATH=. .venv/bin/python bench/bench_viewer.py --playwright /tmp/pw [--bags NAME ...]
        [--repeat 3] [--out DIR] [--variants viewer full new old] [--baseline-rev REV]
        [--rrd OTHER.rrd ...] [--chromium /usr/bin/chromium]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BAGS = ROOT / "bags"


def rerun_binary() -> str:
    """The rerun CLI binary itself (not the Python wrapper, which would outlive a kill)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file():
            return str(exe)
    except ImportError:  # pragma: no cover
        pass
    exe = shutil.which("rerun")
    if not exe:
        raise SystemExit("error: no rerun CLI (pip install rerun-sdk)")
    return exe


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(port: int, timeout: float = 30.0, http: bool = False):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if http:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).read(1)
            else:
                socket.create_connection(("127.0.0.1", port), timeout=2).close()
            return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError(f"nothing answers on port {port} after {timeout:.0f} s")


def measure(rrd: Path, png: Path, playwright: Path, chromium: str, timeout_ms: int, home: Path) -> dict:
    """Serve ``rrd`` to the web viewer, time its first stable full draw, save ``png``."""
    web, grpc = free_port(), free_port()
    env = dict(os.environ, HOME=str(home))
    server = subprocess.Popen([rerun_binary(), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
                               str(rrd)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        wait_for(web, http=True)
        wait_for(grpc)
        url = (f"http://localhost:{web}/?url=" + urllib.parse.quote(f"rerun+http://localhost:{grpc}/proxy", safe=""))
        node_env = dict(env, NODE_PATH=str(playwright / "node_modules"))
        out = subprocess.run(["node", str(HERE / "bench_viewer.js"), url, str(png), str(timeout_ms), "1600", "1000",
                              chromium], capture_output=True, text=True, env=node_env, timeout=timeout_ms / 1000 + 300)
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
        if out.returncode or not lines:
            err = [ln for ln in out.stderr.splitlines() if not ln.startswith(("console:", "    at "))]
            raise RuntimeError(f"{rrd.name}: {(err or ['no result'])[-1]}")
        return json.loads(lines[-1])
    finally:
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:  # pragma: no cover
            server.kill()
            server.wait()


def viewer_only(rrd: Path):
    """The blueprint of a lateral replay with no data at all."""
    import rerun as rr

    from sommer_twin.viz.blueprint import make_blueprint
    from sommer_twin.viz.replay import APPLICATION_ID

    rec = rr.RecordingStream(APPLICATION_ID, recording_id="bench_viewer:viewer-only")
    rec.set_sinks(rr.FileSink(str(rrd)))
    rec.send_blueprint(make_blueprint("amplitude", True, True))
    rec.flush()
    rec.disconnect()


def points(rrd: Path) -> int:
    """Rows of temporal data in ``rrd`` (points and text lines sent)."""
    import rerun as rr

    return sum(c.num_rows for c in rr.chunk.RrdReader(str(rrd)).store().stream() if not c.is_static)


def old_replays(rev: str, bags, out: Path, home: Path) -> dict:
    """Recordings of ``bags`` written by the replay of git revision ``rev`` of this
    repository (``git archive`` into ``out``, run there in a subprocess): {bag: .rrd}."""
    tree = out / f"src_{rev}"
    tree.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    done = {}
    for name in bags:
        rrd = out / f"{name}_old.rrd"
        code = ("import sys; from sommer_twin.viz.replay import replay; "
                "replay(sys.argv[1], save=sys.argv[2])")
        res = subprocess.run([sys.executable, "-c", code, str(BAGS / name), str(rrd)], cwd=tree, capture_output=True,
                             text=True, env=dict(os.environ, HOME=str(home), PYTHONPATH=str(tree)))
        if res.returncode:
            print(f"  {rev}'s replay of {name} failed: {(res.stderr.strip().splitlines() or ['?'])[-1]}", flush=True)
        else:
            done[name] = rrd
    return done


VARIANTS = ("viewer", "full", "new", "old")


def main(argv=None):
    from sommer_twin.tools.sample_bags import SAMPLE_BAGS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", nargs="+", default=sorted(SAMPLE_BAGS), help="sample bags (default: all)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds over every recording (medians; default 3)")
    ap.add_argument("--out", help="directory for the recordings and screenshots (default: a temporary one)")
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=None,
                    help="recordings to measure (default: viewer full new, and old with --baseline-rev)")
    ap.add_argument("--baseline-rev", metavar="REV",
                    help="also measure the recordings written by the replay of this git revision ('old')")
    ap.add_argument("--rrd", nargs="*", default=[], help="further recordings to measure alongside")
    ap.add_argument("--playwright", default=os.environ.get("PLAYWRIGHT_DIR"),
                    help="directory holding node_modules/playwright-core (or PLAYWRIGHT_DIR)")
    ap.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    ap.add_argument("--timeout", type=float, default=180.0, help="s per page before giving up (default 180)")
    args = ap.parse_args(argv)
    for name in args.bags:
        if name not in SAMPLE_BAGS:
            ap.error(f"unknown sample bag {name!r} (known: {', '.join(sorted(SAMPLE_BAGS))})")
    variants = args.variants or ["viewer", "full", "new"] + (["old"] if args.baseline_rev else [])
    if "old" in variants and not args.baseline_rev:
        ap.error("the 'old' recordings need --baseline-rev REV")
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    pw = Path(args.playwright or "")
    if not args.playwright or not (pw / "node_modules" / "playwright-core").is_dir():
        ap.error("no playwright-core: npm install playwright-core into a directory, give it with --playwright")
    if not Path(args.chromium).is_file():
        ap.error(f"no Chromium at {args.chromium} (apt-get install chromium)")
    if not shutil.which("node"):
        ap.error("no node on PATH (apt-get install nodejs)")
    extra = [Path(p) for p in args.rrd]
    for p in extra:
        if not p.is_file():
            ap.error(f"no recording {p}")

    out = Path(args.out or tempfile.mkdtemp(prefix="bench_viewer_"))
    out.mkdir(parents=True, exist_ok=True)
    home = Path(tempfile.mkdtemp(prefix="bench_viewer_home_"))
    os.environ["HOME"] = str(home)  # rerun writes its analytics config there
    from sommer_twin.viz.replay import replay

    base = ("-", "viewer")
    runs = {}
    if "viewer" in variants:
        runs[base] = out / "viewer_only.rrd"
        viewer_only(runs[base])
    old = old_replays(args.baseline_rev, args.bags, out, home) if "old" in variants else {}
    for name in args.bags:
        for variant in ("full", "new"):
            if variant in variants:
                rrd = out / f"{name}_{variant}.rrd"
                replay(BAGS / name, save=rrd, **({"max_points": None} if variant == "full" else {}))
                runs[(name, variant)] = rrd
        if name in old:
            runs[(name, "old")] = old[name]
    for p in extra:
        runs[(p.stem, f"{p.parent.name}/{p.name}")] = p

    load0 = os.getloadavg()
    print(f"load average before: {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f} ({os.cpu_count()} CPUs); "
          f"{args.repeat} round(s) over {len(runs)} recordings; screenshots in {out}", flush=True)
    results = {key: [] for key in runs}
    for r in range(args.repeat):
        for key, rrd in runs.items():
            stem = "viewer_only" if key == base else f"{key[0]}_{key[1]}".replace(".rrd", "")
            png = out / ("".join(c if c.isalnum() or c in "-_" else "_" for c in stem) + ".png")
            try:
                res = measure(rrd, png, pw, args.chromium, int(args.timeout * 1000), home)
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                print(f"  round {r + 1} {key[0]} {key[1]}: {e}", flush=True)
                continue
            results[key].append(res)
            print(f"  round {r + 1} {key[0]:24s} {key[1]:14s} stable after {res['stable_after_ms'] / 1000:6.1f} s, "
                  f"browser CPU {res['cpu_ms'] / 1000:6.1f} s{'' if res['stable'] else ' (NOT stable)'}", flush=True)
    load1 = os.getloadavg()

    def med(key, field):
        vals = [x[field] / 1000 for x in results.get(key, [])]
        return statistics.median(vals) if vals else float("nan")

    def fmt(x, spec=".1f"):
        return "" if x != x else format(x, spec)  # nan: not measured

    print(f"\nload average after: {load1[0]:.1f} {load1[1]:.1f} {load1[2]:.1f}; medians of {args.repeat} round(s)\n")
    print("| bag | recording | points | .rrd MB | first stable draw s | beyond the empty viewer s | browser CPU s "
          "| draw / full | CPU / full |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    viewer_wall = med(base, "stable_after_ms")
    for key, rrd in runs.items():
        wall, cpu = med(key, "stable_after_ms"), med(key, "cpu_ms")
        ref = (key[0], "full")
        label = "viewer only (no data)" if key == base else key[1]
        if key == base:
            ratios = "| | |"
        else:
            ratios = (f"| {fmt(wall / med(ref, 'stable_after_ms'), '.2f')} | {fmt(cpu / med(ref, 'cpu_ms'), '.2f')} |")
        print(f"| {key[0]} | {label} | {points(rrd):,} | {rrd.stat().st_size / 1e6:.2f} | {fmt(wall)} "
              f"| {'' if key == base else fmt(wall - viewer_wall)} | {fmt(cpu)} " + ratios)
    return 0


if __name__ == "__main__":
    sys.exit(main())
