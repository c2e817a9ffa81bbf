"""``snake-console sweep SPEC.toml``: a parameter sweep (docs/design.md §9).

Runs every configuration of the spec (:mod:`console.sweep.spec`) that has no result in
``--out`` yet, in ``--workers`` local processes or on Ray (``--ray auto|ADDRESS``), and
writes ``results.parquet``, ``summary.md`` and ``plots/``. Resumable: a second invocation
runs only what is missing (``--retry-failed`` also reruns the runs that failed). The last
stdout line is one JSON object: runs, ran, skipped, failed, lost, wall time, outputs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="the sweep spec (TOML)")
    p.add_argument("--out", help="output folder (default: sweeps/<spec name>)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (with --ray auto: CPUs of a new local Ray)")
    p.add_argument("--ray", metavar="auto|ADDRESS",
                   help="run on Ray: 'auto' joins or starts a local instance, else a cluster address")
    p.add_argument("--retry-failed", action="store_true", help="rerun the runs recorded as failed")
    p.add_argument("--dry-run", action="store_true", help="list the runs (and which are done); run nothing")


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    from console.runtime.signals import sigterm_as_interrupt
    from console.sweep import run_sweep
    from console.sweep.spec import SpecError, load_spec, runs
    from console.sweep.store import RunStore

    sigterm_as_interrupt()  # `kill` stops the workers too, as Ctrl-C does

    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("sweeps") / Path(args.spec).stem)
    if args.dry_run:
        done = RunStore(out).load() if out.exists() else {}
        for cfg in runs(spec):
            state = "done" if cfg["id"] in done else "todo"
            print(json.dumps({"id": cfg["id"], "state": state, **cfg["columns"]}))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.toml").write_text(Path(args.spec).read_text())
    result = run_sweep(spec, out, workers=args.workers, ray=args.ray, retry_failed=args.retry_failed)
    for lost in result.lost:
        print(f"sweep: lost (not recorded, runs again next time): {lost}", file=sys.stderr)
    print(json.dumps({"runs": len(result.records), "ran": result.ran, "skipped": result.skipped,
                      "failed": result.failed, "lost": len(result.lost),
                      "wall_time": round(result.wall, 1), "out": str(out),
                      "results": str(out / "results.parquet"), "summary": str(out / "summary.md")}))
    return 0 if not result.lost else 1
