"""A cache of finished steps, keyed by their configuration, and the runner that fills it.

A *step* is one unit of the reproduction (collect a data set, train a network,
run one evaluation seed). Its key is a hash of its kind, its configuration and
the keys of the steps it reads, so:

* a step already in the cache is reused, never rerun;
* changing one setting changes the keys of exactly the steps that depend on it
  (and, through their keys, the steps downstream of them), so only those rerun;
* a step is built in ``<kind>/.tmp-<key>/`` and renamed to ``<kind>/<key>/`` only
  after its ``step.json`` is written: a kill at any point leaves either a
  finished step or a temporary directory that the next run discards (collection
  temporaries are resumed instead: a collection job resumes its own shards).

A finished step's ``step.json`` lists every file it wrote (size and SHA-256); a
step whose files no longer verify (damaged, truncated, edited, deleted) is not
reused but removed and recomputed, with a ``repaired`` line saying why.

Steps of a kind that has a *batch task* (training) may run several at once in
one process (:func:`execute_batch`): each still gets its own key, directory and
``step.json``, and the batch task must give each the output it would get alone,
so batching is, like ``workers``, a matter of speed that no result depends on.

Every decision is logged, one whole line each (:func:`selfnav.atomic.append_line`),
to ``steps.log`` beside the cache:
``<UTC time> ran|reused|repaired <kind> <key> <seconds> <name> [(why)]``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, cast

from selfnav import atomic
from selfnav.executors import (
    BACKENDS,
    RayExecutor,
    executor,
    pack_directory,
    unpack_directory,
)
from selfnav.model.kernels import TRAINING_IMPORTS
from selfnav.pools import expect_workers, start_server

#: Bump to invalidate every cached step (a change in what a step writes).
CACHE_VERSION = 1
STEP_FILE = "step.json"
LOG_FILE = "steps.log"
TMP_PREFIX = ".tmp-"

#: ``task(config, inputs, out, context) -> summary``: inputs are the finished
#: output directories of the step's dependencies, in order.
Task = Callable[[dict[str, Any], list[Path], Path, dict[str, Any]], dict[str, Any]]
#: ``batch(configs, inputs, outs, context) -> summaries``: several steps of one
#: kind at once, one entry per step in every list.
BatchTask = Callable[
    [list[dict[str, Any]], list[list[Path]], list[Path], dict[str, Any]], list[dict[str, Any]]
]
#: A batch task and what decides which steps may share a batch: steps of the kind
#: whose ``key(config)`` and inputs are equal (``None``: this step runs alone).
Batching = tuple[BatchTask, Callable[[dict[str, Any]], str | None]]
#: What the step workers import before their first step (a fork server does it once),
#: and collection's kernels compiled there too (:mod:`selfnav.reproduce.warm`).
WORKER_IMPORTS = ("selfnav.reproduce.step_kinds", *TRAINING_IMPORTS, "selfnav.reproduce.warm")


def start_workers(backend: str, workers: int) -> None:
    """Have the one fork server import what the step workers need (collection's pool,
    the first, starts it; the step workers after it fork from it), and start it now
    where pools will run, so its imports overlap this process's planning."""
    if backend == "local" and workers > 1:
        start_server(WORKER_IMPORTS)
    else:
        expect_workers(WORKER_IMPORTS)


#: A step's work against an evaluation run's, for the order steps start in: a network
#: costs tens of seconds where a run costs about one.
KIND_COST = {"train": 10.0}
#: Most steps in one batch (a training batch of 6 paper networks holds ~300 MB).
BATCH_SIZE = 6


@dataclass(eq=False)
class Step:
    """One cached unit of work.

    Attributes:
        kind: which task runs it (``collect``, ``train``, ``evaluate``...).
        name: a readable label for logs and reports (not part of the key).
        config: JSON-able settings that decide the step's output.
        deps: the steps whose outputs it reads.
        inline: run it in the runner's own process (it spreads its own work).
    """

    kind: str
    name: str
    config: dict[str, Any]
    deps: tuple[Step, ...] = ()
    inline: bool = False
    _key: str | None = field(default=None, init=False, repr=False)

    @property
    def key(self) -> str:
        """Hash of kind, configuration and the dependencies' keys."""
        if self._key is None:
            payload = {
                "version": CACHE_VERSION,
                "kind": self.kind,
                "config": self.config,
                "inputs": [d.key for d in self.deps],
            }
            text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
            self._key = hashlib.sha256(text.encode()).hexdigest()[:16]
        return self._key


class StepCache:
    """Finished steps under ``root/<kind>/<key>/``."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    def path(self, step: Step) -> Path:
        return self.root / step.kind / step.key

    def temporary(self, step: Step) -> Path:
        return self.temporary_of(step.kind, step.key)

    def temporary_of(self, kind: str, key: str) -> Path:
        return self.root / kind / f"{TMP_PREFIX}{key}"

    def is_done(self, step: Step) -> bool:
        return (self.path(step) / STEP_FILE).is_file()

    def info(self, step: Step) -> dict[str, Any]:
        """The finished step's ``step.json``."""
        path = self.path(step) / STEP_FILE
        try:
            info = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            raise ValueError(f"{path}: unreadable ({str(exc)[:80]})") from None
        if not isinstance(info, dict):
            raise ValueError(f"{path}: not a step record")
        return info

    def problem(self, step: Step) -> str | None:
        """Why the finished step's files cannot be trusted (``None``: they verify).

        ``step.json`` lists every file the step wrote with its size and SHA-256; a
        file missing, changed or added since makes the step one to recompute.
        """
        try:
            info = self.info(step)
        except ValueError as exc:
            return str(exc)
        if info.get("key") != step.key or not isinstance(info.get("summary"), dict):
            return f"{self.path(step) / STEP_FILE}: not this step's record"
        files = info.get("files")
        if files is None:
            return None  # written before steps listed their files
        if not isinstance(files, dict):
            return f"{self.path(step) / STEP_FILE}: bad file list"
        found = step_files(self.path(step))
        if set(found) != set(files):
            missing = sorted(set(files) - set(found))
            extra = sorted(set(found) - set(files))
            return f"{self.path(step)}: " + (
                f"missing {missing[0]}" if missing else f"unexpected file {extra[0]}"
            )
        for name, (size, sha) in found.items():
            if files[name] != [size, sha]:
                return f"{self.path(step) / name}: changed since the step finished"
        return None


def step_files(directory: Path) -> dict[str, list]:
    """Every file under a step's directory but ``step.json``: ``[size, sha256]`` each."""
    out: dict[str, list] = {}
    for path in sorted(directory.rglob("*")):
        if path.is_file() and path.name != STEP_FILE:
            data = path.read_bytes()
            out[path.relative_to(directory).as_posix()] = [
                len(data),
                hashlib.sha256(data).hexdigest(),
            ]
    return out


def _prepare(step_dict: dict[str, Any], root: str) -> Path:
    """The step's empty (or, resumable, kept) temporary directory."""
    tmp = StepCache(root).temporary_of(step_dict["kind"], step_dict["key"])
    if tmp.exists() and not step_dict["resumable"]:
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True, exist_ok=True)
    return tmp


def _publish(step_dict: dict[str, Any], tmp: Path, summary: dict, seconds: float) -> dict:
    """Write ``step.json`` (listing every file) and rename the directory into place."""
    final = tmp.parent / step_dict["key"]
    info = {
        "kind": step_dict["kind"],
        "key": step_dict["key"],
        "name": step_dict["name"],
        "config": step_dict["config"],
        "inputs": step_dict["inputs"],
        "summary": summary,
        "seconds": round(seconds, 3),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "files": step_files(tmp),
    }
    atomic.write_text(tmp / STEP_FILE, json.dumps(info, indent=1, sort_keys=True) + "\n")
    atomic.publish_directory(tmp, final)
    return info


def execute(
    task: Task, step_dict: dict[str, Any], root: str, inputs: list[str], context: dict
) -> dict[str, Any]:
    """Run one step into its temporary directory, then publish it by renaming.

    Module-level (picklable) so worker processes can run it.
    """
    tmp = _prepare(step_dict, root)
    started = time.perf_counter()
    summary = task(step_dict["config"], [Path(p) for p in inputs], tmp, context)
    return _publish(step_dict, tmp, summary, time.perf_counter() - started)


def execute_batch(
    batch: BatchTask,
    step_dicts: list[dict[str, Any]],
    root: str,
    inputs: list[list[str]],
    context: dict,
) -> list[dict[str, Any]]:
    """Run several steps of one kind in one call, then publish each as :func:`execute` does.

    Each step's ``seconds`` is its share of the batch's time. Module-level (picklable).
    """
    tmps = [_prepare(d, root) for d in step_dicts]
    started = time.perf_counter()
    summaries = batch(
        [d["config"] for d in step_dicts],
        [[Path(p) for p in ins] for ins in inputs],
        tmps,
        context,
    )
    share = (time.perf_counter() - started) / len(step_dicts)
    return [_publish(d, t, s, share) for d, t, s in zip(step_dicts, tmps, summaries, strict=True)]


def execute_detached(
    run: Task | BatchTask,
    step_dicts: list[dict[str, Any]],
    context: dict,
    *inputs: dict[str, bytes],
) -> list[tuple[dict[str, Any], float, dict[str, bytes]]]:
    """Run one step (a task) or a batch of steps (a batch task) anywhere.

    For a worker that may not see the cache's disk (a Ray node): the inputs arrive
    as packed directories, one per distinct input key in the order the steps name
    them, and each step's output goes back packed with its summary and its share of
    the time; the runner writes the files into the step's temporary directory and
    publishes it.
    """
    keys = list(dict.fromkeys(k for d in step_dicts for k in d["inputs"]))
    with tempfile.TemporaryDirectory(prefix="selfnav-step-") as work:
        where = {
            key: unpack_directory(files, Path(work) / "inputs" / key)
            for key, files in zip(keys, inputs, strict=True)
        }
        dirs = [[where[k] for k in d["inputs"]] for d in step_dicts]
        outs = [Path(work) / d["kind"] / d["key"] for d in step_dicts]
        for out in outs:
            out.mkdir(parents=True)
        configs = [d["config"] for d in step_dicts]
        started = time.perf_counter()
        if len(step_dicts) == 1:
            summaries = [cast(Task, run)(configs[0], dirs[0], outs[0], context)]
        else:
            summaries = cast(BatchTask, run)(configs, dirs, outs, context)
        share = (time.perf_counter() - started) / len(step_dicts)
        return [(s, share, pack_directory(o)) for s, o in zip(summaries, outs, strict=True)]


@dataclass
class RunStats:
    """What one run of the runner did: keys ran and reused, per kind, and wall time."""

    ran: list[Step] = field(default_factory=list)
    reused: list[Step] = field(default_factory=list)
    repaired: list[Step] = field(default_factory=list)
    seconds: float = 0.0
    step_seconds: dict[str, float] = field(default_factory=dict)

    def count(self, which: str, kind: str | None = None) -> int:
        steps = self.ran if which == "ran" else self.reused
        return sum(1 for s in steps if kind is None or s.kind == kind)

    def add(self, other: RunStats) -> None:
        """Count ``other``'s steps and time as this run's too (a section run apart)."""
        self.ran += other.ran
        self.reused += other.reused
        self.repaired += other.repaired
        self.seconds += other.seconds
        self.step_seconds.update(other.step_seconds)

    def seconds_by_kind(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for s in self.ran:
            out[s.kind] = out.get(s.kind, 0.0) + self.step_seconds.get(s.key, 0.0)
        return {k: round(v, 2) for k, v in out.items()}


def _ordered(steps: Iterable[Step]) -> list[Step]:
    """Every step and its dependencies, dependencies first, each once."""
    seen: dict[str, Step] = {}

    def visit(s: Step) -> None:
        if s.key in seen:
            return
        for d in s.deps:
            visit(d)
        seen[s.key] = s

    for s in steps:
        visit(s)
    return list(seen.values())


def _longest_path_first(units: list[list[Step]]) -> list[list[Step]]:
    """``units`` by the estimated work on the longest chain each one starts, longest first.

    Ready units go to the workers in this order, so the long chains (a training
    batch and the evaluations waiting on it) start first and the short units
    fill in around them, instead of a long one starting last and running alone
    at the end. A step's work is guessed from its kind (:data:`KIND_COST`); the
    order only decides when a unit runs, never what it computes.
    """
    unit_of = {s.key: i for i, unit in enumerate(units) for s in unit}
    after: dict[int, set[int]] = {i: set() for i in range(len(units))}
    for i, unit in enumerate(units):
        for s in unit:
            for d in s.deps:
                if d.key in unit_of and unit_of[d.key] != i:
                    after[unit_of[d.key]].add(i)
    chain: dict[int, float] = {}

    def length(i: int) -> float:
        if i not in chain:
            own = sum(KIND_COST.get(s.kind, 1.0) for s in units[i])
            chain[i] = own + max((length(j) for j in after[i]), default=0.0)
        return chain[i]

    order = sorted(range(len(units)), key=lambda i: -length(i))
    return [units[i] for i in order]


class Runner:
    """Runs steps that are not in the cache, in dependency order, on worker processes or Ray.

    Args:
        root: cache directory.
        tasks: the function for each step kind.
        workers: processes (or concurrent Ray tasks) for non-inline steps (1, local:
            all in this process).
        context: passed to every task (worker counts, backends: never part of a key).
        log: where to append the one-line log of every step (``root/../steps.log``).
        echo: called with each log line (e.g. ``print``).
        batches: kinds whose steps may run several in one call (see :data:`Batching`).
        backend: ``local`` processes, or ``ray``: every non-inline step (or batch) a
            Ray task (any step kind: a task is a plain function of picklable arguments).
        address: the Ray cluster (``None``: ``RAY_ADDRESS``, else a local Ray).

    Attributes:
        on_step: called (in this process) with each step once it is in the cache,
            ran or reused, for work that can start as soon as its steps are done.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        tasks: Mapping[str, Task],
        workers: int = 1,
        context: dict[str, Any] | None = None,
        log: str | os.PathLike | None = None,
        echo: Callable[[str], None] | None = None,
        batches: Mapping[str, Batching] | None = None,
        backend: str = "local",
        address: str | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        self.cache = StepCache(root)
        self.batches = dict(batches or {})
        self.tasks = tasks
        self.workers = max(1, int(workers))
        self.context = dict(context or {})
        self.log = Path(log) if log else self.cache.root.parent / LOG_FILE
        self.echo = echo
        self.backend = backend
        self.address = address
        self.on_step: Callable[[Step], None] | None = None

    def _record(self, what: str, step: Step, seconds: float = 0.0, note: str = "") -> None:
        stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
        line = f"{stamp} {what} {step.kind} {step.key} {seconds:.2f} {step.name}"
        if note:
            line += f" ({note})"
        atomic.append_line(self.log, line)
        if self.echo is not None:
            self.echo(line)

    def _step_dict(self, step: Step) -> dict[str, Any]:
        if step.kind not in self.tasks:
            raise ValueError(f"no task for step kind {step.kind!r}")
        return {
            "kind": step.kind,
            "key": step.key,
            "name": step.name,
            "config": step.config,
            "inputs": [d.key for d in step.deps],
            "resumable": step.inline,
        }

    def _inputs(self, step: Step) -> list[str]:
        return [str(self.cache.path(d)) for d in step.deps]

    def _job(self, step: Step) -> tuple:
        step_dict = self._step_dict(step)
        return (
            self.tasks[step.kind],
            step_dict,
            str(self.cache.root),
            self._inputs(step),
            self.context,
        )

    def _unit_job(self, unit: list[Step]) -> tuple[Callable, tuple]:
        """What runs one unit (a step, or a batch of steps): the function and its arguments."""
        if len(unit) == 1:
            return execute, self._job(unit[0])
        batch, _ = self.batches[unit[0].kind]
        args = (
            batch,
            [self._step_dict(s) for s in unit],
            str(self.cache.root),
            [self._inputs(s) for s in unit],
            self.context,
        )
        return execute_batch, args

    def _units(self, steps: list[Step]) -> list[list[Step]]:
        """Steps in runnable units: alone, or batched with steps of the same kind, batch
        key and inputs.

        A kind's batchable steps are split into ``workers`` batches or more (at
        most :data:`BATCH_SIZE` each), so that batching never idles a worker.
        """
        alone: list[list[Step]] = []
        groups: dict[tuple[str, str, tuple[str, ...]], list[Step]] = {}
        for s in steps:
            key = self.batches[s.kind][1](s.config) if s.kind in self.batches else None
            if key is None:
                alone.append([s])
            else:
                groups.setdefault((s.kind, key, tuple(d.key for d in s.deps)), []).append(s)
        units: list[list[Step]] = []
        for members in groups.values():
            count = max(self.workers, math.ceil(len(members) / BATCH_SIZE))
            size = math.ceil(len(members) / count)
            units.extend(members[i : i + size] for i in range(0, len(members), size))
        return _longest_path_first(units + alone)

    @contextlib.contextmanager
    def _locked(self):
        self.cache.root.mkdir(parents=True, exist_ok=True)
        with (self.cache.root / ".lock").open("w") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise ValueError(
                    f"{self.cache.root}: another reproduction is running in this directory"
                ) from None
            yield

    def run(self, steps: Iterable[Step], settled: Iterable[Step] = ()) -> RunStats:
        """Make sure every step (and what it depends on) is in the cache.

        ``settled``: steps the caller's previous run just verified or ran (the inputs of
        a section run apart), taken as done without checking or logging them again.
        """
        known = {s.key for s in settled}
        started = time.perf_counter()
        stats = RunStats()
        with self._locked():
            order = _ordered(steps)
            todo = []
            for s in order:
                if s.key in known:
                    continue
                if self.cache.is_done(s):
                    problem = self.cache.problem(s)
                    if problem is None:
                        stats.reused.append(s)
                        self._record("reused", s)
                        self._settled(s)
                        continue
                    self._record("repaired", s, note=f"failed verification, recomputing: {problem}")
                    stats.repaired.append(s)
                    shutil.rmtree(self.cache.path(s))
                todo.append(s)
            # Inline steps (collection) spread their own work: run them first, alone.
            for s in [s for s in todo if s.inline]:
                info = execute(*self._job(s))
                self._finish(s, info, stats)
            units = self._units([s for s in todo if not s.inline])
            if self.backend == "local" and (self.workers == 1 or len(units) <= 1):
                for unit in units:
                    fn, args = self._unit_job(unit)
                    self._finish_unit(unit, fn(*args), stats)
            elif units:
                with executor(self.backend, self.workers, self.address, WORKER_IMPORTS) as pool:
                    self._run_pool(units, stats, pool)
        stats.seconds = time.perf_counter() - started
        return stats

    def _finish_unit(self, unit: list[Step], result: Any, stats: RunStats) -> None:
        for step, info in zip(unit, result if len(unit) > 1 else [result], strict=True):
            self._finish(step, info, stats)

    def _finish(self, step: Step, info: dict, stats: RunStats) -> None:
        stats.ran.append(step)
        stats.step_seconds[step.key] = float(info["seconds"])
        self._record("ran", step, float(info["seconds"]))
        self._settled(step)

    def _settled(self, step: Step) -> None:
        if self.on_step is not None:
            self.on_step(step)

    def _submit(self, unit: list[Step], pool: Executor, shipped: dict[str, Any]) -> Future:
        """Start ``unit`` on ``pool``; on Ray its inputs travel packed (stored once each)."""
        fn, args = self._unit_job(unit)
        if not isinstance(pool, RayExecutor):
            return pool.submit(fn, *args)
        deps = list({d.key: d for s in unit for d in s.deps}.values())
        for d in deps:
            if d.key not in shipped:
                shipped[d.key] = pool.put(pack_directory(self.cache.path(d)))
        run = self.tasks[unit[0].kind] if len(unit) == 1 else self.batches[unit[0].kind][0]
        step_dicts = [self._step_dict(s) for s in unit]
        refs = [shipped[d.key] for d in deps]
        return pool.submit(execute_detached, run, step_dicts, self.context, *refs)

    def _landed(self, unit: list[Step], future: Future, pool: Executor) -> Any:
        """The finished unit's info; a detached unit's files are written and published here."""
        if not isinstance(pool, RayExecutor):
            return future.result()
        infos = []
        for step, (summary, seconds, files) in zip(unit, future.result(), strict=True):
            tmp = self.cache.temporary(step)
            if tmp.exists():
                shutil.rmtree(tmp)
            unpack_directory(files, tmp)
            infos.append(_publish(self._step_dict(step), tmp, summary, seconds))
        return infos if len(unit) > 1 else infos[0]

    def _run_pool(self, units: list[list[Step]], stats: RunStats, pool: Executor) -> None:
        waiting = list(units)
        running: dict[Future, list[Step]] = {}
        shipped: dict[str, Any] = {}
        try:
            while waiting or running:
                ready = [
                    u for u in waiting if all(self.cache.is_done(d) for s in u for d in s.deps)
                ]
                for unit in ready:
                    waiting.remove(unit)
                    running[self._submit(unit, pool, shipped)] = unit
                if not running:
                    names = ", ".join(s.name for u in waiting for s in u)
                    raise RuntimeError(f"steps whose inputs never finished: {names}")
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    unit = running.pop(future)
                    self._finish_unit(unit, self._landed(unit, future, pool), stats)
        except BaseException:
            for future in running:
                future.cancel()
            raise
