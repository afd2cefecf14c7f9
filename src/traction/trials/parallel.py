"""Running many trials: in-process, on a local process pool, or on a Ray cluster; with a cache.

Every backend runs the same :func:`~traction.trials.runner.run_trial` on the same specs, so the
same seeds give identical summaries whichever backend ran them. Completed trials are cached as
one JSON file per trial, named by the trial's config hash and written atomically, so an
interrupted sweep resumes where it stopped. A trial whose worker dies is recorded as an error;
the others finish.
"""

from __future__ import annotations

import json
import math
import os
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError
from ..io import atomic_write_text
from .runner import LoopTiming, TrialSpec, TrialSummary, dependency_fingerprint, run_trial

__all__ = ["TrialCache", "run_many", "summary_from_dict"]

Backend = Literal["local", "ray"]
Progress = Callable[[int, int], None]

#: How long the up-front check of a Ray cluster's nodes waits for their answers, in [s].
NODE_CHECK_TIMEOUT = 60.0

#: What to do about a Ray node whose environment differs (both checks end with it).
_SAME_VERSIONS_HINT = "install the same versions on every node, or run with --backend local"


def summary_from_dict(data: dict[str, Any]) -> TrialSummary:
    """Inverse of ``dataclasses.asdict`` for a summary (JSON turns tuples into lists)."""
    fields = dict(data)
    for key in ("mean_slip", "max_slip", "angle_rms"):
        fields[key] = tuple(math.nan if v is None else float(v) for v in fields[key])
    for key in ("mean_slip_all", "qp_found_rate", "mean_solve_us"):
        if fields.get(key) is None:
            fields[key] = math.nan
    fields["timing"] = LoopTiming(**fields["timing"])
    return TrialSummary(**fields)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class TrialCache:
    """Completed trial summaries on disk, one ``<config-hash>.json`` per trial.

    Args:
        folder: Cache folder (created on first write).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)

    def path(self, spec: TrialSpec) -> Path:
        """Where the spec's summary lives."""
        return self.folder / f"{spec.config_hash()}.json"

    def get(self, spec: TrialSpec) -> TrialSummary | None:
        """The cached summary, or None (a corrupt file counts as missing)."""
        p = self.path(spec)
        if not p.is_file():
            return None
        try:
            return summary_from_dict(json.loads(p.read_text())["summary"])
        except (ValueError, KeyError, TypeError):
            return None

    def put(self, spec: TrialSpec, summary: TrialSummary) -> None:
        """Store a summary atomically (errors are not cached: they are retried next time)."""
        if summary.outcome == "error":
            return
        record = {
            "scenario": spec.scenario.name,
            "estimator": spec.estimator,
            "controller": spec.controller,
            "seed": spec.seed,
            "summary": _jsonable(asdict(summary)),
        }
        atomic_write_text(self.path(spec), json.dumps(record, indent=1, sort_keys=True))


def _summary_only(spec: TrialSpec) -> TrialSummary:
    """Top-level (picklable) worker: run a trial, keep only its summary."""
    return run_trial(spec, record=False).summary


def _fingerprinted(spec: TrialSpec) -> tuple[str, TrialSummary]:
    """Top-level (picklable) Ray worker: the worker's :func:`dependency_fingerprint` and the
    trial's summary."""
    return _node_fingerprint(), _summary_only(spec)


def environment_mismatch(theirs: str, ours: str) -> str | None:
    """What differs between a worker's :func:`dependency_fingerprint` and this process's, as
    ``name=theirs there, ours here`` items (None where they are the same)."""
    if theirs == ours:
        return None
    mine = dict(item.partition("=")[::2] for item in ours.split(";"))
    other = dict(item.partition("=")[::2] for item in theirs.split(";"))
    changed = [
        f"{name} {other.get(name, '?')} there, {mine.get(name, '?')} here"
        for name in dict.fromkeys([*mine, *other])
        if other.get(name) != mine.get(name)
    ]
    return "; ".join(changed)


def _node_fingerprint() -> str:
    """Top-level (picklable) Ray task: the node's :func:`dependency_fingerprint`."""
    return dependency_fingerprint()


def _check_ray_nodes(ray: Any, ours: str, timeout: float = NODE_CHECK_TIMEOUT) -> None:
    """Refuse, before any trial runs, a Ray cluster whose live nodes' environments differ
    from this process's (``ours``, a :func:`dependency_fingerprint`): one zero-CPU task pinned
    to each node. A node that does not answer within ``timeout`` [s] is left to the per-trial
    check in :func:`_run_ray`, as is one that joins later."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    probe = ray.remote(num_cpus=0)(_node_fingerprint)
    refs = {}
    for node in ray.nodes():
        if node.get("Alive"):
            pin = NodeAffinitySchedulingStrategy(node["NodeID"], soft=False)
            where = node.get("NodeManagerAddress") or node["NodeID"]
            refs[probe.options(scheduling_strategy=pin).remote()] = where
    if not refs:
        return
    ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=timeout)
    differs = []
    for ref in ready:
        try:
            theirs = ray.get(ref)
        except Exception:  # a node that fails the probe is left to the per-trial check
            continue
        changed = environment_mismatch(theirs, ours)
        if changed is not None:
            differs.append(f"node {refs[ref]}: {changed}")
    if differs:
        raise ConfigError(
            "the Ray cluster's environment differs from this machine's ("
            + "; ".join(differs)
            + f"): {_SAME_VERSIONS_HINT}"
        )


def _crashed(spec: TrialSpec, exc: BaseException) -> TrialSummary:
    return TrialSummary.empty(
        spec.label(), spec.seed, "error", f"worker failed: {type(exc).__name__}: {exc}"
    )


def run_many(
    specs: Sequence[TrialSpec],
    workers: int = 1,
    backend: Backend = "local",
    address: str | None = None,
    cache: TrialCache | None = None,
    progress: Progress | None = None,
) -> list[TrialSummary]:
    """Run trials and return their summaries in the order of ``specs``.

    Args:
        specs: The trials.
        workers: Local processes (1 runs in this process). Ignored with ``backend="ray"``.
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address: ``host:port``, ``ray://host:port`` or ``"auto"`` (the
            cluster this machine belongs to); ``None`` takes ``RAY_ADDRESS`` from the
            environment if set, else starts a new local Ray instance (never one found on
            the machine: a cluster stopped without ``ray stop`` leaves its address behind,
            and Ray would wait on it for ever).
        cache: Skip trials already in the cache, and store new ones.
        progress: Called with (done, total) as trials finish.
    """
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    results: list[TrialSummary | None] = [None] * len(specs)
    todo: list[int] = []
    for i, spec in enumerate(specs):
        hit = cache.get(spec) if cache is not None else None
        if hit is not None:
            results[i] = hit
        else:
            todo.append(i)
    done = len(specs) - len(todo)
    if progress is not None:
        progress(done, len(specs))

    def finish(i: int, summary: TrialSummary) -> None:
        nonlocal done
        results[i] = summary
        if cache is not None:
            cache.put(specs[i], summary)
        done += 1
        if progress is not None:
            progress(done, len(specs))

    if backend == "ray":
        _run_ray(specs, todo, address, finish)
    elif backend != "local":
        raise ConfigError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    elif workers == 1 or len(todo) <= 1:
        for i in todo:
            try:
                summary = _summary_only(specs[i])
            except Exception as exc:  # as a pool worker's failure is: recorded, the rest run
                summary = _crashed(specs[i], exc)
            finish(i, summary)
    else:
        _run_pool(specs, todo, workers, finish)
    missing = [i for i, r in enumerate(results) if r is None]
    if missing:  # every path above finishes every trial or raises
        raise RuntimeError(f"trials {missing} produced no summary")  # pragma: no cover
    return [r for r in results if r is not None]


def _run_pool(
    specs: Sequence[TrialSpec],
    todo: list[int],
    workers: int,
    finish: Callable[[int, TrialSummary], None],
) -> None:
    """Run ``todo`` on a local process pool. On an interrupt (Ctrl-C) or any other exception the
    worker processes are ended (the queued trials then fail with the pool and never run), and
    the trials that had finished meanwhile are still kept (cached) before the exception goes
    on."""
    pool = ProcessPoolExecutor(max_workers=workers)
    futures: dict[Future[TrialSummary], int] = {
        pool.submit(_summary_only, specs[i]): i for i in todo
    }
    pending = set(futures)
    try:
        for future in as_completed(futures):
            pending.discard(future)
            i = futures[future]
            try:
                summary = future.result()
            except Exception as exc:  # the worker process died
                summary = _crashed(specs[i], exc)
            finish(i, summary)
    except BaseException:
        done = [f for f in pending if f.done() and not f.cancelled() and f.exception() is None]
        # The executor has no public way to stop running tasks: end its worker processes. Its
        # manager thread then fails every queued trial as broken and stops, which the shutdown
        # waits for. (The futures are not cancelled first: Python 3.11's manager thread would
        # then try to fail a cancelled future and print an InvalidStateError traceback.)
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=True)
        for future in done:  # keep (cache) what had finished meanwhile
            finish(futures[future], future.result())
        raise
    pool.shutdown()


#: Seconds to wait for a Ray head's port to answer before giving up (Ray itself retries a
#: refused connection for minutes, printing a warning every few seconds).
RAY_CONNECT_TIMEOUT = 5.0


def _probe_ray_address(address: str, source: str = "--address") -> None:
    """Refuse a ``host:port`` (or ``ray://host:port``) address whose port does not answer.

    ``"auto"`` and other forms are left to Ray. ``source`` names where the address came from
    (``--address`` or ``RAY_ADDRESS``), for the message.

    Raises:
        ConfigError: for a port out of range or one that refuses or times out.
    """
    client = address.startswith("ray://")
    bare = address.removeprefix("ray://")
    host, sep, port_text = bare.rpartition(":")
    if not sep or not host or not port_text.isdigit():
        return
    port = int(port_text)
    drop = "drop --address" if source == "--address" else "unset RAY_ADDRESS"
    if not 0 < port < 65536:
        raise ConfigError(f"{source} {address!r}: the port must be in 1..65535")
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=RAY_CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        reason = (
            f"no answer within {RAY_CONNECT_TIMEOUT:g} s"
            if isinstance(exc, TimeoutError)
            else (exc.strerror or str(exc))
        )
        start = (
            "a head's Ray Client server (`ray start --head` opens one on port 10001)"
            if client
            else f"one with `ray start --head --port {port}`"
        )
        raise ConfigError(
            f"no Ray cluster answers at {address!r} ({source}; {reason}): start {start}, "
            f"pass the address `ray status` prints on its head node, or {drop} for a local "
            "Ray"
        ) from exc


def _run_ray(
    specs: Sequence[TrialSpec],
    todo: list[int],
    address: str | None,
    finish: Callable[[int, TrialSummary], None],
) -> None:
    """Run ``todo`` as Ray tasks (see :func:`run_many`). A cluster with a live node that has
    other versions of Python, the architecture or the libraries behind the results
    (:func:`dependency_fingerprint`) than this process is refused before any trial runs
    (:class:`~traction.errors.ConfigError` naming them); a trial whose worker still has
    others is reported as an error naming them, and not cached."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--backend ray needs Ray: pip install 'traction[ray]' (or pip install ray)"
        ) from None
    started = False
    if not ray.is_initialized():
        source = "--address"
        if address is None:
            address, source = os.environ.get("RAY_ADDRESS") or "local", "RAY_ADDRESS"
        _probe_ray_address(address, source)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except Exception as exc:  # Ray's own errors are many and unexported: any is fatal here
            last_line = (str(exc).strip().splitlines() or [repr(exc)])[-1]
            if address == "local":
                where, hint = "a local Ray instance", "see Ray's logs under /tmp/ray"
            else:
                where = f"the Ray cluster at {address!r} ({source})"
                hint = "check the address (`ray status` on the head node prints it)"
            raise ConfigError(
                f"could not start or reach {where}: {type(exc).__name__}: {last_line}; {hint}"
            ) from exc
        started = True
    # A trial run under other library versions differs in its last digits (and the cache
    # would file it under this machine's versions): such a cluster is refused up front, and
    # a trial that still runs on such a node (one that joined later) is an error, not a
    # result.
    ours = dependency_fingerprint()
    try:
        _check_ray_nodes(ray, ours)
        remote = ray.remote(_fingerprinted)
        refs = {remote.remote(specs[i]): i for i in todo}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                i = refs[ref]
                try:
                    theirs, summary = ray.get(ref)
                except Exception as exc:  # a task failed or its worker died
                    finish(i, _crashed(specs[i], exc))
                    continue
                differs = environment_mismatch(theirs, ours)
                if differs is not None:
                    summary = TrialSummary.empty(
                        specs[i].label(),
                        specs[i].seed,
                        "error",
                        f"the Ray worker's environment differs from this machine's ({differs}): "
                        + _SAME_VERSIONS_HINT,
                    )
                finish(i, summary)
    finally:
        if started:
            ray.shutdown()
