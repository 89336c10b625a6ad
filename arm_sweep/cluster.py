"""Running a sweep: runs grouped into tasks of equal cost, serially or on Dask (the caller's
client, or a LocalCluster on 127.0.0.1), rows written as tasks complete."""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from arm_sweep.runs import Run, build, run_task
from arm_sweep.spec import Spec, SpecError, load_spec
from arm_sweep.table import RESULTS, Table

SPEC = "spec.yaml"


def group_runs(todo: list[tuple[int, dict]], workers: int, steps_per_task: int = 300_000,
               least_steps: int = 30_000):
    """Runs in tasks of about ``steps_per_task`` plant steps at most (a few seconds of work),
    smaller while that leaves fewer than 16 tasks per worker (so the last tasks balance
    across workers), but on average not under ``least_steps`` (~0.2 s at 170,000 steps/s:
    Dask's ~5 ms per task is then ~3 %, see bench/sweep.py). The task count is a multiple of
    ``workers`` and the runs, in order, are cut into tasks of equal cost to within one run:
    with 13 equal tasks on 2 workers one would do 7 while the other waits."""
    def cost(run):
        duration = run["duration"] or 6.0
        return duration * run["rate_hz"] * run["substeps"] * (4 if run["hold"] == "continuous"
                                                               else 1)
    if not todo:
        return []
    costs = [cost(run) for _, run in todo]
    total = sum(costs)
    target = max(min(steps_per_task, total / (16 * workers)), least_steps)
    count = min(workers * max(1, int(total // (target * workers))), len(todo))
    tasks = [[] for _ in range(count)]
    done = 0.0
    for item, run_cost in zip(todo, costs):
        middle = done + 0.5 * run_cost  # a run goes where the middle of its cost falls
        tasks[min(int(middle / total * count), count - 1)].append(item)
        done += run_cost
    return [task for task in tasks if task]


@dataclass
class SweepSummary:
    out: Path
    total: int
    done: int
    skipped: int
    diverged: int
    failed: int
    tasks: int
    interrupted: bool = False


def _build_all(runs: list[dict]) -> list[Run]:
    """Every run's Run, here where the spec is read: each robot file loaded and each
    scenario planned once (a bad file or scenario is the user's one-line error, exit 2,
    not a failed row per run); the workers then open no file."""
    from arm_loop.settings import SettingsError
    from arm_planner.errors import ScenarioError
    try:
        return [build(run) for run in runs]
    except (SettingsError, ScenarioError) as error:
        raise SpecError(str(error)) from None


def _prepare_out(spec: Spec, out: Path, resume: bool):
    import pyarrow.parquet as pq
    out.mkdir(parents=True, exist_ok=True)
    results = out / RESULTS
    copy = out / SPEC
    existing = None
    if results.exists():
        if not resume:
            raise SpecError(f"{results}: exists already: pass --resume to go on with it, or "
                            f"choose another --out")
        if copy.exists() and copy.read_text() != spec.text:
            raise SpecError(f"{copy}: differs from {spec.source}: --resume needs the same spec")
        existing = pq.read_table(results)
    if not copy.exists() or copy.read_text() != spec.text:
        copy.write_text(spec.text)
    return existing


def sweep(spec: str | Path | Spec, out: str | Path, *, client=None, workers: int | None = None,
          resume: bool = False, progress: bool = True,
          steps_per_task: int = 300_000) -> SweepSummary:
    """Run a sweep (see the module docstring). spec: a spec file or a ``Spec``
    (``load_spec``, ``parse_spec``). client: a ``distributed.Client`` of the caller's
    cluster, used and left open (None: a LocalCluster of ``workers`` processes on 127.0.0.1,
    default one per core, closed at the end; ``workers=0``: serially in this process,
    without Dask). A run carries its robots and trajectory by content, so any worker of any
    cluster that has the package can run it. --resume runs again every run whose key (its
    content) is not in the table. Ctrl-C writes the rows done so far and re-raises
    KeyboardInterrupt."""
    spec = spec if isinstance(spec, Spec) else load_spec(spec)
    out = Path(out)
    runs = spec.runs()
    items = _build_all(runs)
    existing = _prepare_out(spec, out, resume)
    if existing is not None:  # rows of runs whose content has changed since are stale
        import pyarrow as pa
        import pyarrow.compute as pc
        existing = existing.filter(pc.is_in(existing.column("run_key"),
                                            value_set=pa.array([item.key for item in items])))
    done_keys = set(existing.column("run_key").to_pylist()) if existing is not None else set()
    todo = [(i, run) for i, run in enumerate(runs) if items[i].key not in done_keys]
    table = Table(out / RESULTS, spec, runs, existing)
    if workers is None:
        workers = os.cpu_count() or 1
    if client is not None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
    grouped = group_runs(todo, 1 if workers == 0 else workers, steps_per_task)
    tasks = [[(i, items[i]) for i, _ in task] for task in grouped]
    summary = SweepSummary(out, len(runs), 0, len(runs) - len(todo), 0, 0, len(tasks))
    from tqdm import tqdm
    bar = tqdm(total=len(todo), unit="run", disable=not progress, desc="sweep", leave=True)
    try:
        for rows in _execute(tasks, client, workers):
            table.add(rows)
            bar.update(len(rows))
            summary.done += len(rows)
            summary.diverged += sum(row["diverged"] for row in rows)
            summary.failed += sum(bool(row["error"]) and not row["diverged"] for row in rows)
            if table.due():
                table.write()
    except KeyboardInterrupt:
        summary.interrupted = True
        table.write()
        bar.close()
        raise
    bar.close()
    table.write(final=True)
    return summary


def local_cluster(workers: int):
    """A Dask LocalCluster of ``workers`` processes of one thread, every server of it (the
    scheduler, the workers, their HTTP endpoints) on 127.0.0.1 and free ports."""
    import dask
    from dask.distributed import LocalCluster
    # the workers' statistical profiler samples their stacks every 10 ms: 2-3 % of a
    # sweep's time (bench/sweep.py), for a profile that nobody reads here
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0",
                            worker_dashboard_address="127.0.0.1:0", silence_logs=50)


def _task_key(task) -> str:
    text = json.dumps([[index, item.key] for index, item in task])
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _execute(tasks, client, workers: int):
    """Yield each task's rows as it completes: serially, on the caller's client, or on a
    LocalCluster of ``workers`` made here."""
    if not tasks:
        return
    if client is None and workers == 0:
        for task in tasks:
            yield run_task(task)
        return
    from dask.distributed import Client, as_completed
    cluster = None
    if client is None:
        cluster = local_cluster(workers)
        own = client = Client(cluster)
    else:
        own = None
    try:
        # a task's key names its content: the same runs give the same rows on any worker
        futures = [client.submit(run_task, task, key=f"arm-motion-sweep-{_task_key(task)}")
                   for task in tasks]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            client.cancel(futures)
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def report(out: str | Path) -> list[Path]:
    """Plots of a sweep's table (PNG) in DIR, and DIR/report.md; returns the figure paths."""
    from arm_sweep import plots
    return plots.report(Path(out))
