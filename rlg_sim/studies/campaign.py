"""Landing campaigns: many seeded landings over uncertain conditions, in chunks (ROS-free).

A campaign (:class:`Campaign`) is a parameter file, a spec (rlg_sim.studies.campaign_spec: the
distributions), a sample count, a seed, a sampling method and a chunk size. Its samples are
cut into chunks of `chunk_size` consecutive indices; :func:`run_chunk` draws a chunk's
conditions (they depend on the seed and the indices only) and lands them as batches through
run_landing, on the true roll, exactly as `rlg sweep` does. The keys of
rlg_sim.studies.batch_inputs.PER_ENTRY_KEYS vary within one batch; any other key (the mass, a servo
register...) is one of the plant's constants, so each distinct value of those lands as a
batch of its own (a `choice` costs one batch per value and chunk; a continuous distribution
on such a key costs one batch per landing, much slower).

:func:`run_campaign` runs the chunks in this process, on local worker processes, or as
tasks on a Dask distributed cluster (a `distributed.Client`); each chunk's result depends
only on its indices, so every way gives the same landings, and a chunk recomputed after a
lost worker replaces, never adds to, its first result (results are keyed by chunk). With an
output directory each chunk is written as it finishes (chunks/chunk_NNNNNN.npz), which is
what `resume` continues from. Early stop (`until_ci`) checks the chunks in index order
(after chunk k it looks at chunks 0..k only), so where a campaign stops does not depend on
how many workers ran it.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rlg_sim.loop.landing import OUTCOMES, run_landing
from rlg_sim.params.config import ConfigError
from rlg_sim.params.params import Params
from rlg_sim.studies.batch_inputs import PER_ENTRY_KEYS, batch_inputs, entry_values
from rlg_sim.studies.campaign_spec import METHODS, CampaignSpec, SpecError, unit_samples

#: Per-landing results kept (run_landing's per-entry metrics of the same names).
RESULT_FIELDS = ("outcome", "touchdown_s", "level_settle_s", "max_abs_roll_rad",
                 "peak_joint_torque_nm")
#: Confidence level of the reported intervals (Wilson score interval).
CONFIDENCE = 0.95
#: Chunk size by default: each task carries thousands of landings (one compiled batch).
DEFAULT_CHUNK = 2048
#: How often [s] run_campaign looks at its stop request while chunks run.
POLL_S = 0.25


@dataclass(frozen=True)
class Campaign:
    """What a campaign runs. params: the parameter file's, with the spec's fixed values
    applied; duration_s [s] of each landing."""

    params: Params
    spec: CampaignSpec
    samples: int
    seed: int = 0
    method: str = "random"
    chunk_size: int = DEFAULT_CHUNK
    duration_s: float = 5.0
    #: the spec's fixed values as applied to params (with what they imply: entry_values)
    fixed: dict[str, Any] = field(default_factory=dict)

    def chunks(self) -> list[tuple[int, int]]:
        """[start, stop) of every chunk, in index order."""
        c = self.chunk_size
        return [(a, min(a + c, self.samples)) for a in range(0, self.samples, c)]

    def inputs(self, start: int, stop: int) -> dict[str, NDArray]:
        """{key: values (stop - start,)} of the varying keys for samples start..stop-1."""
        u = unit_samples(self.method, self.seed, self.spec.dimensions, self.samples, start,
                         stop)
        return self.spec.values(u)

    def manifest(self) -> dict[str, Any]:
        """What identifies the campaign's landings (written next to its chunks)."""
        return {"samples": self.samples, "seed": self.seed, "method": self.method,
                "chunk_size": self.chunk_size, "duration_s": self.duration_s,
                "spec": self.spec.to_yaml(), "params": _params_fingerprint(self.params)}


def _params_fingerprint(params: Params) -> dict[str, Any]:
    return {f"{s}:{k}": v for (s, k), v in sorted(params.flat.items())}


def prepare(params: Params, spec: CampaignSpec, samples: int, *, seed: int = 0,
            method: str = "random", chunk_size: int = DEFAULT_CHUNK,
            duration_s: float | None = None) -> Campaign:
    """A Campaign, checked before anything runs; SpecError names what is wrong."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SpecError(f"samples {samples!r}: expected an integer >= 1")
    if not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise SpecError(f"seed {seed!r}: expected an integer in [0, 2^63)")
    if method not in METHODS:
        raise SpecError(f"method {method!r}: expected one of {', '.join(METHODS)}")
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise SpecError(f"chunk size {chunk_size!r}: expected an integer >= 1")
    fixed = {k: v[0].item() if hasattr(v[0], "item") else v[0] for k, v in
             entry_values(params, {k: [v] for k, v in spec.fixed.items()}).items()}
    if fixed:
        try:
            params = params.with_overrides(fixed)
        except ConfigError as exc:
            raise SpecError(f"the spec's fixed values: {exc}") from None
    duration = params.scenario.duration if duration_s is None else float(duration_s)
    if not (math.isfinite(duration) and duration > 0):
        raise SpecError(f"duration {duration!r} s: expected > 0")
    if "terrain.slope_rad" in {d.key for d in spec.varying}:
        from rlg_sim.studies.batch_inputs import SLOPED_KINDS

        kinds = next((d.values for d in spec.varying if d.key == "terrain.kind"),
                     (params.terrain.kind,))
        if not any(k in SLOPED_KINDS for k in kinds):
            raise SpecError(f"terrain.slope_rad: terrain.kind {params.terrain.kind!r} has no "
                            f"slope (expected one of {', '.join(SLOPED_KINDS)})")
    c = Campaign(params, spec, samples, seed, method, chunk_size, duration, fixed)
    # The first landings' conditions build and validate (a cross-check such as
    # mu_dynamic <= mu_static, or a batch key's value), before any worker starts.
    probe = min(samples, 64)
    _batches(c, c.inputs(0, probe), probe)
    return c


def _batches(c: Campaign, inputs: dict[str, NDArray], n: int) -> list[tuple[Params, NDArray]]:
    """The batches of n landings: (their parameters, their indices in the chunk)."""
    batch_keys = [k for k in inputs if k not in PER_ENTRY_KEYS]
    if not batch_keys:
        return [(c.params, np.arange(n))]
    combos: dict[tuple, list[int]] = {}
    for i, combo in enumerate(zip(*(inputs[k].tolist() for k in batch_keys), strict=True)):
        combos.setdefault(combo, []).append(i)
    out = []
    for combo, idx in combos.items():
        try:
            prm = c.params.with_overrides(dict(zip(batch_keys, combo, strict=True)))
        except ConfigError as exc:
            raise SpecError(f"a sampled landing cannot run: {exc}") from None
        out.append((prm, np.asarray(idx)))
    return out


def run_chunk(c: Campaign, start: int, stop: int) -> dict[str, NDArray]:
    """Land samples start..stop-1: {"index", each varying key, each RESULT_FIELDS}, (n,)."""
    n = stop - start
    inputs = c.inputs(start, stop)
    per_entry = {k: v for k, v in inputs.items() if k in PER_ENTRY_KEYS}
    out: dict[str, NDArray] = {"index": np.arange(start, stop)}
    out.update(inputs)
    res = {f: np.empty(n, dtype=np.int64 if f == "outcome" else float) for f in RESULT_FIELDS}
    for prm, idx in _batches(c, inputs, n):
        try:
            terrain, cond = batch_inputs(prm, {k: v[idx] for k, v in per_entry.items()},
                                         batch=len(idx))
        except ValueError as exc:
            raise SpecError(f"a sampled landing cannot run: {exc}") from None
        run = run_landing(prm, batch=len(idx), terrain=terrain, conditions=cond, record=False,
                          duration_s=c.duration_s)
        for f in RESULT_FIELDS:
            res[f][idx] = run.metrics[f]
    out.update(res)
    return out


@dataclass
class CampaignResult:
    """The landings counted (chunks 0..k in order, concatenated: data[name] (n,)), how the
    run went: wall_s [s] of this run, chunks run now and loaded from disk, whether the
    early stop ended it."""

    campaign: Campaign
    data: dict[str, NDArray]
    wall_s: float
    chunks_run: int = 0
    chunks_loaded: int = 0
    landings_run: int = 0
    stopped_early: bool = False
    where: str = "local"
    notes: list[str] = field(default_factory=list)

    @property
    def samples(self) -> int:
        return len(self.data["index"])

    def outcome_names(self) -> NDArray:
        return np.asarray(OUTCOMES)[self.data["outcome"]]


def wilson(k: int | NDArray, n: int, confidence: float = CONFIDENCE) -> tuple:
    """Wilson score interval of k successes in n trials: (p, low, high)."""
    from scipy.special import ndtri

    z = float(ndtri(0.5 + confidence / 2.0))
    k = np.asarray(k, dtype=float)
    if n <= 0:
        nan = np.full(k.shape, math.nan)
        return nan, nan, nan
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # (exactly 0 and 1 at the ends, where rounding would leave 1e-19)
    low = np.where(k == 0, 0.0, np.maximum(centre - half, 0.0))
    high = np.where(k == n, 1.0, np.minimum(centre + half, 1.0))
    return p, low, high


def ci_narrow_enough(counts: NDArray, n: int, width: float) -> bool:
    """True when every outcome's Wilson interval (counts per OUTCOMES, n landings) is
    narrower than `width`."""
    _, lo, hi = wilson(counts, n)
    return bool(np.all(hi - lo < width))


# -- output directory ---------------------------------------------------------------------

def _chunk_path(out_dir: Path, k: int) -> Path:
    return out_dir / "chunks" / f"chunk_{k:06d}.npz"


def _write_chunk(out_dir: Path, k: int, data: dict[str, NDArray]) -> None:
    path = _chunk_path(out_dir, k)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **data)
    os.replace(tmp, path)  # a chunk on disk is whole or absent


def start_directory(c: Campaign, out_dir: Path, resume: bool) -> dict[int, dict[str, NDArray]]:
    """Create (or, with resume, check) out_dir; return the chunks already written there.

    Raises SpecError when resume finds a different campaign (another seed, spec, file...)
    than the one asked for, or when a new campaign would mix with an old one's chunks.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "chunks").mkdir(exist_ok=True)
    manifest_path = out_dir / "manifest.json"
    mine = c.manifest()
    done: dict[int, dict[str, NDArray]] = {}
    if manifest_path.exists():
        theirs = json.loads(manifest_path.read_text())
        same_design = {k: v for k, v in theirs.items() if k != "samples"} == {
            k: v for k, v in mine.items() if k != "samples"}
        grows = theirs.get("samples") == mine["samples"] or c.method != "lhs"
        if not resume:
            if any((out_dir / "chunks").glob("chunk_*.npz")):
                raise SpecError(f"{out_dir} holds another campaign's chunks: pass --resume "
                                f"{out_dir} to continue it, or another --out")
        elif not (same_design and grows):
            diff = sorted(k for k in mine if theirs.get(k) != mine[k])
            raise SpecError(f"{out_dir}: the campaign written there differs in "
                            f"{', '.join(diff)}; resume continues the same campaign")
        if resume:
            for k, (a, b) in enumerate(c.chunks()):
                path = _chunk_path(out_dir, k)
                if not path.exists():
                    continue
                with np.load(path) as z:
                    data = {name: z[name] for name in z.files}
                idx = data.get("index")
                if idx is None or len(idx) != b - a or (len(idx) and idx[0] != a):
                    continue  # another chunking: recompute it
                done[k] = data
    elif resume:
        raise SpecError(f"{out_dir}: no campaign to resume (no manifest.json)")
    manifest_path.write_text(json.dumps(mine, indent=1) + "\n")
    return done


# -- running ------------------------------------------------------------------------------

class _Inline:
    """An executor that runs each task at once in this process (workers = 1)."""

    def submit(self, fn: Callable, *args: Any) -> cf.Future:
        f: cf.Future = cf.Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed back through the future
            f.set_exception(exc)
        return f

    def shutdown(self, cancel_futures: bool = False) -> None:
        pass


def run_campaign(c: Campaign, *, workers: int = 1, client: Any = None,
                 out_dir: Path | None = None, resume: bool = False,
                 until_ci: float | None = None,
                 progress: Callable[[float], None] | None = None,
                 stop: Callable[[], bool] | None = None) -> CampaignResult:
    """Run (or, with resume and out_dir, continue) campaign c.

    workers: local processes (1: in this process); client: a distributed.Client, whose
    cluster runs the chunks instead. until_ci: stop once every outcome's interval is
    narrower than this. progress(fraction of the samples counted) as chunks finish.
    stop: polled between chunks (at least every POLL_S); True cancels what is queued, lets
    the running chunks end (kept on disk with out_dir) and raises KeyboardInterrupt, from
    here, where no executor lock is held (a Ctrl-C's own KeyboardInterrupt can land inside
    the executor's bookkeeping and hang its shutdown).
    """
    if until_ci is not None and not 0 < until_ci < 1:
        raise SpecError(f"until_ci {until_ci!r}: expected a width in (0, 1)")
    chunks = c.chunks()
    done = start_directory(c, out_dir, resume) if out_dir is not None else {}
    loaded = len(done)
    counts = np.zeros(len(OUTCOMES), dtype=np.int64)
    prefix, counted, stop_at = 0, 0, None

    def advance() -> None:
        nonlocal prefix, counted, stop_at
        while stop_at is None and prefix < len(chunks) and prefix in done:
            out = done[prefix]["outcome"]
            counts[:] += np.bincount(out, minlength=len(OUTCOMES))
            counted += len(out)
            prefix += 1
            if until_ci is not None and ci_narrow_enough(counts, counted, until_ci):
                stop_at = prefix
        if progress is not None:
            progress(counted / c.samples)

    started = time.perf_counter()
    advance()
    if client is not None:
        import distributed

        where = f"dask {getattr(client.scheduler, 'address', client)}"
        slots = max(sum(client.nthreads().values()), 1)

        def submit(k: int) -> Any:
            a, b = chunks[k]
            return client.submit(run_chunk, c, a, b, pure=False)

        def wait(fs: list) -> set:
            try:
                return set(distributed.wait(fs, timeout=POLL_S,
                                            return_when="FIRST_COMPLETED").done)
            except TimeoutError:  # (distributed's timeout raises)
                return set()
        executor: Any = None
    else:
        workers = max(1, int(workers))
        slots = workers
        where = f"{workers} local worker{'s' if workers > 1 else ''}"
        if workers == 1:
            executor = _Inline()
        else:
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            executor = cf.ProcessPoolExecutor(workers, mp_context=ctx)

        def submit(k: int) -> Any:
            a, b = chunks[k]
            return executor.submit(run_chunk, c, a, b)

        def wait(fs: list) -> set:
            return cf.wait(fs, timeout=POLL_S, return_when=cf.FIRST_COMPLETED).done
    todo = [k for k in range(len(chunks)) if k not in done]
    # With an early stop, keep only a few chunks in flight past the counted prefix, so a
    # campaign that stops wastes little; without, queue them all.
    window = len(todo) if until_ci is None else 2 * slots
    if isinstance(executor, _Inline):
        window = 1  # (it runs a task as it is submitted: one at a time, written as it ends)
    running: dict[Any, int] = {}
    ran = ran_landings = 0
    try:
        while stop_at is None and (todo or running):
            if stop is not None and stop():
                raise KeyboardInterrupt
            while todo and len(running) < window:
                k = todo.pop(0)
                running[submit(k)] = k
            for f in wait(list(running)):
                k = running.pop(f)
                data = f.result()
                if k not in done:  # a recomputed chunk replaces nothing twice
                    done[k] = data
                    ran += 1
                    ran_landings += len(data["index"])
                    if out_dir is not None:
                        _write_chunk(out_dir, k, data)
            advance()
    finally:
        for f in running:
            f.cancel()
        if executor is not None:
            executor.shutdown(cancel_futures=True)
    wall = time.perf_counter() - started
    last = prefix if stop_at is None else stop_at
    parts = [done[k] for k in range(last)]
    data = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]} if parts else {}
    return CampaignResult(c, data, wall, chunks_run=ran, chunks_loaded=loaded,
                          landings_run=ran_landings,
                          stopped_early=stop_at is not None and stop_at < len(chunks),
                          where=where)
