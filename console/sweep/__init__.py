"""Parameter sweeps (docs/design.md §9): a spec → runs → records → Parquet, Markdown, plots.

:func:`run_sweep` runs every configuration of a :class:`~console.sweep.spec.Spec` that has no
record in the output folder yet (``retry_failed`` also reruns the recorded failures), on local
processes or on Ray, storing each record the moment it comes back
(:class:`~console.sweep.store.RunStore`), then writes ``results.parquet``, ``summary.md`` and
the plots (:mod:`console.sweep.report`) over every run of the spec.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .progress import Progress
from .spec import Spec, runs
from .store import RunStore, rows, write_parquet


@dataclass
class SweepResult:
    records: list[dict[str, Any]]
    """Every run of the spec that has a record, in the spec's order."""
    ran: int = 0
    """Runs executed by this invocation."""
    skipped: int = 0
    """Runs already recorded before it."""
    failed: int = 0
    """Runs (of this invocation) that came back with an error."""
    lost: list[str] = field(default_factory=list)
    """Runs the engine lost (not recorded: the next invocation runs them)."""
    wall: float = 0.0
    out: Path | None = None
    total: int = 0
    """Runs in the spec."""


def run_sweep(spec: Spec, out: str | Path, workers: int = 1, ray: str | None = None,
              retry_failed: bool = False, report: bool = True, stream=None) -> SweepResult:
    """Run what is missing of ``spec`` into ``out`` (see the module docstring)."""
    from .engine import connect_ray, run_local, run_ray

    t0 = time.perf_counter()
    store = RunStore(out)
    _write_fields(store.out, spec)
    configs = list({c["id"]: c for c in runs(spec)}.values())
    done = store.load()
    todo = [c for c in configs if c["id"] not in done
            or (retry_failed and "error" in done[c["id"]])]
    result = SweepResult(records=[], skipped=len(configs) - len(todo), out=store.out,
                         total=len(configs))
    bar = Progress(len(configs), result.skipped, stream or sys.stderr)
    started = False
    try:
        if ray:
            started = connect_ray(ray, workers)
            stream_ = run_ray(todo)
        else:
            stream_ = run_local(todo, workers)
        for cfg, record, lost in stream_:
            if record is None:
                result.lost.append(f"{cfg['id']} {cfg['columns']}: {lost}")
                bar.update(failed=True)
                continue
            store.write(record)
            result.ran += 1
            result.failed += "error" in record
            bar.update(failed="error" in record)
    finally:
        bar.close()
        if started:
            import ray as ray_
            ray_.shutdown()
        done = store.load()
        result.records = [done[c["id"]] for c in configs if c["id"] in done]
        result.wall = time.perf_counter() - t0
        if report:
            write_outputs(store.out, spec, result)
    return result


def write_outputs(out: Path, spec: Spec, result: SweepResult) -> None:
    """results.parquet, summary.md and the plots over every recorded run of the spec."""
    from .report import plots, summary_markdown

    write_parquet(out / "results.parquet", rows(result.records, spec.varied))
    figures = plots(result.records, spec, out / "plots")
    (out / "summary.md").write_text(summary_markdown(result.records, spec, figures, result.wall,
                                                     result.total))


def _write_fields(out: Path, spec: Spec) -> None:
    """The generated fields beside the results (so a run can be repeated with ``run``)."""
    if not spec.generated:
        return
    from controller.world.generate import dumps

    folder = out / "fields"
    folder.mkdir(parents=True, exist_ok=True)
    for name, doc in spec.generated.items():
        text = dumps(doc)
        path = folder / f"{name}.json"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)


def run_preset(document: dict[str, Any], command: str, out: str | Path | None, workers: int = 1,
               ray: str | None = None) -> tuple[Spec, SweepResult]:
    """A command's preset sweep (``experiments``, ``goals``): the spec ``document`` parsed
    (a malformed one exits with ``command: reason``), run into ``out`` or a temporary folder,
    no report written. A run another sweep already made (same configuration, same id) keeps
    that sweep's columns on disk; its record is relabelled with this spec's."""
    import tempfile

    from console.runtime.signals import sigterm_as_interrupt

    from .spec import SpecError, parse_spec

    sigterm_as_interrupt()  # `kill` stops the workers too, as Ctrl-C does

    try:
        spec = parse_spec(document)
    except SpecError as exc:
        raise SystemExit(f"{command}: {exc}") from None
    with tempfile.TemporaryDirectory(prefix=f"{command}-") as tmp:
        result = run_sweep(spec, out or tmp, workers=workers, ray=ray, report=False)
    columns = {cfg["id"]: cfg["columns"] for cfg in runs(spec)}
    result.records = [{**rec, "columns": columns.get(rec["id"], rec["columns"])}
                      for rec in result.records]
    return spec, result
