"""Sweeps end to end on local processes and on Ray (``ray.init`` local, 2 CPUs): results,
resuming, a failing run, a sweep killed half way, and the same rows from both engines."""

import contextlib
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from console.sweep import run_sweep
from console.sweep.spec import parse_spec
from console.sweep.store import TIMING_COLUMNS, rows

SMALL = """
fields = ["A"]
cases = [1]
seeds = [0, 1]
poses = ["truth"]
duration = {duration}
[vary]
a_o = [10.0, 30.0]
"""
FAILING = """
fields = ["A"]
cases = [1]
poses = ["truth"]
duration = 1
[vary]
n = [9, 7]       # field A starts with 8 yaw angles: a 7-link robot cannot stand on it
"""


def _spec(text):
    return parse_spec(tomllib.loads(text))


def _comparable(result, spec):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
            for r in rows(result.records, spec.varied)]


def test_local_sweep_writes_results_and_resumes(tmp_path):
    import pyarrow.parquet as pq

    spec = _spec(SMALL.format(duration=2))
    first = run_sweep(spec, tmp_path, workers=2)
    assert (first.ran, first.skipped, first.failed, first.lost) == (4, 0, 0, [])
    table = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert len(table) == 4
    for key in ("run", "field", "case", "seed", "a_o", "collisions", "min_clearance",
                "goal_reached", "sim_time", "pose_error_m.mean", "error"):
        assert key in table[0]
    assert {(r["seed"], r["a_o"]) for r in table} == {(0, 10.0), (0, 30.0), (1, 10.0), (1, 30.0)}
    assert all(r["sim_time"] == pytest.approx(2.0) and r["error"] is None for r in table)
    text = (tmp_path / "summary.md").read_text()
    assert "## By a_o" in text and "| 10.0 | 2 | 0 |" in text and "[0.00, 0.66]" in text
    png = np.asarray(Image.open(tmp_path / "plots" / "a_o.png").convert("RGB"), dtype=int)
    coloured = np.abs(png - png.mean(axis=2, keepdims=True)).sum(axis=2) > 60  # not grey/white
    assert coloured.mean() > 0.002  # the plotted lines and points are there
    again = run_sweep(spec, tmp_path, workers=2)
    assert (again.ran, again.skipped) == (0, 4)
    assert _comparable(again, spec) == _comparable(first, spec)


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = _spec(FAILING)
    result = run_sweep(spec, tmp_path, workers=1)
    assert (result.ran, result.failed) == (2, 1)
    bad = next(r for r in result.records if "error" in r)
    good = next(r for r in result.records if "summary" in r)
    assert bad["columns"]["n"] == 7 and "phi" in bad["error"] and "Traceback" in bad["traceback"]
    assert good["summary"]["sim_time"] == pytest.approx(1.0)
    assert "## Failed runs" in (tmp_path / "summary.md").read_text()
    again = run_sweep(spec, tmp_path, workers=1)
    assert again.ran == 0  # recorded failures are not missing runs
    assert run_sweep(spec, tmp_path, workers=1, retry_failed=True).ran == 1


def _kill_half_way(tmp_path, extra: list[str], total: int) -> dict[str, bytes]:
    """Start the sweep command, SIGKILL its process group once some runs are stored,
    and return the stored records (name → bytes)."""
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(SMALL.format(duration=8))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "console.cli", "sweep", str(spec_file),
                             "--out", str(out), *extra], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((out / "runs").glob("*.json"))) >= 1:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    stored = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert 1 <= len(stored) < total, "the sweep must be killed half way"
    return stored


def test_killed_local_sweep_resumes_only_the_missing_runs(tmp_path):
    stored = _kill_half_way(tmp_path, ["--workers", "1"], total=4)
    spec = _spec(SMALL.format(duration=8))
    result = run_sweep(spec, tmp_path / "out", workers=2)
    assert (result.ran, result.skipped) == (4 - len(stored), len(stored))
    for name, data in stored.items():  # what was done before the kill is kept as it was
        assert (tmp_path / "out" / "runs" / name).read_bytes() == data
    assert len(result.records) == 4 and all("summary" in r for r in result.records)


def _children(pid: int) -> set[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return False


def test_sigterm_stops_the_sweep_and_its_workers(tmp_path):
    # A service manager or `kill` sends SIGTERM to the sweep's process only: before, its
    # spawn workers ran on, orphaned, to the end of their runs.
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(SMALL.format(duration=60))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "console.cli", "sweep", str(spec_file),
                             "--out", str(out), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:  # the pool's two workers
            workers = {c for c in _children(proc.pid) if "spawn_main" in
                       Path(f"/proc/{c}/cmdline").read_bytes().decode(errors="replace")}
            time.sleep(0.1)
        assert len(workers) == 2, workers
        time.sleep(3.0)  # they are in their runs now
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "workers outlived the sweep"
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not list((out / "runs").glob("*.json"))  # 60 s runs: none finished, none torn


# ---- Ray -------------------------------------------------------------------------------
def test_killed_ray_sweep_resumes_only_the_missing_runs(tmp_path):
    # Runs before the Ray fixture below: the sweep process starts its own local Ray instance
    # (2 CPUs) and is killed with it; the resumed sweep runs the rest on local processes.
    import ray

    assert not ray.is_initialized()
    stored = _kill_half_way(tmp_path, ["--ray", "auto", "--workers", "2"], total=4)
    result = run_sweep(_spec(SMALL.format(duration=8)), tmp_path / "out", workers=2)
    assert (result.ran, result.skipped) == (4 - len(stored), len(stored))
    for name, data in stored.items():
        assert (tmp_path / "out" / "runs" / name).read_bytes() == data
    assert {r["id"] for r in result.records} >= {Path(n).stem for n in stored}


@pytest.fixture(scope="module")
def ray_local():
    import ray  # installed by `make test` (the test extra)

    from console.sweep.engine import connect_ray

    assert not ray.is_initialized()
    assert connect_ray("auto", workers=2)  # no cluster running: a local one, 2 CPUs
    assert ray.cluster_resources()["CPU"] == 2
    yield ray
    ray.shutdown()


def test_ray_gives_the_same_rows_as_local_processes(tmp_path, ray_local):
    spec = _spec(SMALL.format(duration=2))
    local = run_sweep(spec, tmp_path / "local", workers=2)
    on_ray = run_sweep(spec, tmp_path / "ray", ray="auto")
    assert on_ray.ran == 4 and local.ran == 4
    assert _comparable(on_ray, spec) == _comparable(local, spec)
    assert {r["pid"] for r in on_ray.records}.isdisjoint({os.getpid()})


def test_ray_records_a_failing_run(tmp_path, ray_local):
    result = run_sweep(_spec(FAILING), tmp_path, ray="auto")
    assert (result.ran, result.failed) == (2, 1)
    assert "phi" in next(r for r in result.records if "error" in r)["error"]
