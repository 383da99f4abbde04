"""Building a HAOI-Lang dataset: one shard per object instance, resumable, in parallel.

:func:`build_dataset` splits the work into units (one object instance each), runs a generator on
each (default: physics synthesis, :func:`haoi_envs.data.synthesis.synthesize_unit`) in local
processes or on a Ray cluster, writes each unit's shard atomically with a JSON sidecar that holds
its checksum and counts, and finally writes ``manifest.json`` with splits and statistics.

Resuming: a unit whose shard and sidecar exist, whose sidecar was made with the same arguments
(``fingerprint``) and whose SHA-256 matches is skipped. A damaged shard is rebuilt. Temporary files
of an interrupted build are removed at the start. A shard under its final name is always complete
(it is written to a temporary name and renamed).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import json
import logging
import os
import sys
import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from haoi_envs.config import JsonConfig
from haoi_envs.constants import CATEGORIES
from haoi_envs.data.errors import BuildMismatchError, DatasetError, OptionalDependencyError
from haoi_envs.data.manifest import Manifest, ShardEntry, category_stats, save_manifest
from haoi_envs.data.schema import (
    REJECTION_REASONS,
    SCHEMA_VERSION,
    SPLITS,
    RejectedAttempt,
    SequenceRecord,
)
from haoi_envs.data.shard import TMP_MARKER, atomic_write_json, sha256_file, write_shard
from haoi_envs.data.splits import DEFAULT_SPLIT_FRACTIONS, assign_splits
from haoi_envs.errors import InvalidArgumentError, check_choice

logger = logging.getLogger(__name__)

BACKENDS = ("local", "ray")
DEFAULT_GENERATOR = "haoi_envs.data.synthesis:synthesize_unit"
"""``module:function`` that turns a :class:`Unit` into a :class:`UnitResult`."""
SIDECAR_SUFFIX = ".json"
LOCK_NAME = ".build.lock"


@dataclass(frozen=True)
class BuildConfig(JsonConfig):
    """Arguments of one dataset build.

    Attributes:
        out: output directory.
        categories: categories to build.
        instances_per_category: instances 0..N-1 of each category.
        grasps_per_instance: grasp points (one attempt each) per instance (paper: 200).
        seed: the build seed (grasps, tasks, captions and splits all follow from it).
        workers: local worker processes (1: in this process); Ray: tasks in flight.
        backend: ``"local"`` or ``"ray"``.
        frames: frames recorded per sequence.
        targets_per_instance: distinct start/goal values per instance (paper: 10).
        split_fractions: train, val, test fractions of each category's instances.
        generator: ``module:function`` generating one unit.
        variants: ``None``: each instance's own variant; else variants to build for every
            instance of the categories that have them (one shard each), e.g.
            ``("door", "drawer")``.
        options: extra generator options (JSON-serialisable).
        splits: ``None``: every instance; else build only the instances that these splits
            hold, assigned over all ``instances_per_category`` instances as a full build
            assigns them (e.g. ``("test",)``: more held-out sequences, with more grasps per
            instance, for evaluation on the same unseen objects).
    """

    out: str
    categories: tuple[str, ...] = CATEGORIES
    instances_per_category: int = 40
    grasps_per_instance: int = 200
    seed: int = 0
    workers: int = 1
    backend: str = "local"
    frames: int = 100
    targets_per_instance: int = 10
    split_fractions: tuple[float, float, float] = DEFAULT_SPLIT_FRACTIONS
    generator: str = DEFAULT_GENERATOR
    variants: tuple[str, ...] | None = None
    options: dict = field(default_factory=dict)
    splits: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", os.fspath(self.out))
        object.__setattr__(self, "categories", tuple(self.categories))
        if not self.categories:
            raise InvalidArgumentError(f"give at least one category; valid: {list(CATEGORIES)}")
        for c in self.categories:
            check_choice("category", c, CATEGORIES)
        if len(set(self.categories)) != len(self.categories):
            raise InvalidArgumentError(f"categories repeat: {list(self.categories)}")
        check_choice("backend", self.backend, BACKENDS)
        for name in ("instances_per_category", "grasps_per_instance", "workers", "frames",
                     "targets_per_instance"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidArgumentError(f"{name} must be a positive integer, got {v!r}")
        if self.frames < 2:
            raise InvalidArgumentError(f"frames must be at least 2, got {self.frames}")
        if ":" not in self.generator:
            raise InvalidArgumentError(
                f"generator must be 'module:function', got {self.generator!r}"
            )
        if self.variants is not None:
            object.__setattr__(self, "variants", tuple(self.variants))
        if self.splits is not None:
            object.__setattr__(self, "splits", tuple(self.splits))
            if not self.splits:
                raise InvalidArgumentError(f"give at least one split; valid: {list(SPLITS)}")
            for name in self.splits:
                check_choice("split", name, SPLITS)

    def instance_splits(self, category: str) -> dict[str, list[int]]:
        """The split of each of a category's ``instances_per_category`` instances."""
        return assign_splits(
            category, range(self.instances_per_category), self.seed, self.split_fractions
        )

    def fingerprint(self, unit: Unit) -> str:
        """Hash of everything that determines a unit's shard contents."""
        gen = resolve_generator(self.generator)
        d = {
            "schema_version": SCHEMA_VERSION,
            "generator": self.generator,
            "generator_version": gen.version,
            "grasps_per_instance": self.grasps_per_instance,
            "seed": self.seed,
            "frames": self.frames,
            "targets_per_instance": self.targets_per_instance,
            "options": self.options,
            "unit": dataclasses.astuple(unit),
        }
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Unit:
    """One unit of work: an object instance (and optionally a variant), one shard.

    Attributes:
        category: object category.
        instance: instance index.
        variant: variant name, or ``""`` for the instance's own variant.
    """

    category: str
    instance: int
    variant: str = ""

    @property
    def shard_file(self) -> str:
        """Shard path relative to the dataset root, e.g. ``laptop/laptop-003.h5``."""
        tail = f"-{self.variant}" if self.variant else ""
        return f"{self.category}/{self.category}-{self.instance:03d}{tail}.h5"

    def seed(self, build_seed: int) -> int:
        """A seed for this unit derived from the build seed."""
        h = zlib.crc32(f"{self.category}/{self.instance}/{self.variant}".encode())
        return (int(build_seed) * 0x9E3779B1 + h) & 0x7FFFFFFF


@dataclass(frozen=True)
class UnitResult:
    """What a generator produced for one unit.

    Attributes:
        records: accepted sequences.
        rejected: rejected attempts.
        attrs: extra shard attributes (e.g. the object's joint names).
        seconds: time spent generating, s.
    """

    records: tuple[SequenceRecord, ...]
    rejected: tuple[RejectedAttempt, ...] = ()
    attrs: dict = field(default_factory=dict)
    seconds: float = 0.0


@dataclass(frozen=True)
class UnitOutcome:
    """A unit after :func:`build_unit`: its shard entry (split left empty) and timing."""

    unit: Unit
    entry: ShardEntry
    skipped: bool
    seconds: float


@runtime_checkable
class UnitGenerator(Protocol):
    """What ``haoi data build --generator module:name`` calls for each unit.

    Attributes:
        version: part of every shard's fingerprint: change it when the generator's output for
            the same arguments changes, and builds made before are rebuilt, not mixed.
    """

    version: str

    def __call__(self, unit: Unit, config: BuildConfig) -> UnitResult: ...


class VersionedGenerator:
    """A generator function with its version (made by :func:`unit_generator`)."""

    def __init__(self, fn: Callable[[Unit, BuildConfig], UnitResult], version: str):
        if not isinstance(version, str) or not version:
            raise InvalidArgumentError(
                f"a generator's version must be a non-empty string, got {version!r}"
            )
        self.fn, self.version = fn, version
        functools.update_wrapper(self, fn)

    def __call__(self, unit: Unit, config: BuildConfig) -> UnitResult:
        return self.fn(unit, config)


def unit_generator(version: str) -> Callable[[Callable], VersionedGenerator]:
    """Decorator: a function ``(unit, config) -> UnitResult`` as a :class:`UnitGenerator`."""

    def wrap(fn: Callable[[Unit, BuildConfig], UnitResult]) -> VersionedGenerator:
        return VersionedGenerator(fn, version)

    return wrap


def resolve_generator(spec: str) -> UnitGenerator:
    """Imports a ``module:name`` generator.

    Raises:
        InvalidArgumentError: the module or name does not exist, or is not a
            :class:`UnitGenerator` (a callable with a ``version`` string).
    """
    mod_name, _, fn_name = spec.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as e:
        raise InvalidArgumentError(f"generator module {mod_name!r} cannot be imported: {e}") from e
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        raise InvalidArgumentError(f"generator {spec!r}: {mod_name} has no function {fn_name!r}")
    if not isinstance(fn, UnitGenerator) or not isinstance(fn.version, str):
        raise InvalidArgumentError(
            f"generator {spec!r} has no version string: make it with "
            "@haoi_envs.data.build.unit_generator(version=...)"
        )
    return fn


def plan_units(config: BuildConfig) -> list[Unit]:
    """Every unit of a build, in category then instance order.

    With ``config.variants``, each instance of a category is built once per listed variant that
    the category has (categories with none of them are built with their own variants). With
    ``config.splits``, only the instances of those splits are.
    """
    out = []
    for c in config.categories:
        keep: list[int] = list(range(config.instances_per_category))
        if config.splits is not None:
            sp = config.instance_splits(c)
            keep = sorted(i for name in config.splits for i in sp[name])
        vs: tuple[str, ...] = ("",)
        if config.variants is not None:
            from haoi_envs.objects import variants as category_variants

            have = [v for v in config.variants if v in category_variants(c)]
            vs = tuple(have) or ("",)
        out += [Unit(c, i, v) for i in keep for v in vs]
    return out


def sidecar_path(shard_path: str) -> str:
    """The sidecar JSON of a shard."""
    return shard_path + SIDECAR_SUFFIX


def existing_entry(config: BuildConfig, unit: Unit) -> ShardEntry | None:
    """The entry of a unit's shard if it is complete, intact and made with these arguments.

    Returns:
        The entry, or ``None`` when the unit must be (re)built (missing, partial or damaged).

    Raises:
        BuildMismatchError: the shard was made with other arguments.
    """
    path = os.path.join(config.out, unit.shard_file)
    side = sidecar_path(path)
    if not (os.path.isfile(path) and os.path.isfile(side)):
        return None
    try:
        with open(side, encoding="utf-8") as f:
            entry = ShardEntry.from_json(json.load(f))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if entry.fingerprint != config.fingerprint(unit):
        raise BuildMismatchError(
            f"{path!r} was built with other arguments (fingerprint {entry.fingerprint}, now "
            f"{config.fingerprint(unit)}); use another --out directory, or --overwrite to rebuild"
        )
    if os.path.getsize(path) != entry.bytes or sha256_file(path) != entry.sha256:
        logger.warning("haoi data build: rebuilding damaged shard %r", path)
        return None
    return entry


def build_unit(unit: Unit, config: BuildConfig) -> UnitOutcome:
    """Generates one unit and writes its shard, then its sidecar (runs in a worker)."""
    t0 = time.perf_counter()
    gen = resolve_generator(config.generator)
    result = gen(unit, config)
    path = os.path.join(config.out, unit.shard_file)
    fp = config.fingerprint(unit)
    attrs = {"category": unit.category, "instance": unit.instance, "variant": unit.variant,
             "fingerprint": fp, **result.attrs}  # fmt: skip
    digest = write_shard(path, result.records, result.rejected, attrs)
    reasons = {r: 0 for r in REJECTION_REASONS}
    for a in result.rejected:
        reasons[a.reason] += 1
    variant = unit.variant or (result.records[0].variant if result.records else "")
    entry = ShardEntry(
        file=unit.shard_file,
        category=unit.category,
        instance=unit.instance,
        variant=variant,
        split="",
        sha256=digest,
        bytes=os.path.getsize(path),
        num_sequences=len(result.records),
        num_frames=sum(r.num_frames for r in result.records),
        num_rejected=len(result.rejected),
        rejected_by_reason=reasons,
        num_captions=len({r.caption for r in result.records}),
        fingerprint=fp,
    )
    atomic_write_json(sidecar_path(path), entry.to_json())
    return UnitOutcome(unit, entry, False, time.perf_counter() - t0)


def _init_worker() -> None:
    """Keeps each worker process on one thread (the pool already uses every core)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _run_local(units: Sequence[Unit], config: BuildConfig) -> Iterator[UnitOutcome | tuple]:
    if config.workers <= 1 or len(units) <= 1:
        for u in units:
            try:
                yield build_unit(u, config)
            except (KeyboardInterrupt, BuildMismatchError):
                raise
            except Exception as e:  # reported per unit below
                yield (u, e)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=config.workers, mp_context=ctx, initializer=_init_worker)
    try:
        futures = {pool.submit(build_unit, u, config): u for u in units}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except BuildMismatchError:
                raise
            except Exception as e:  # reported per unit below
                yield (futures[fut], e)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def require_ray():
    """Imports Ray.

    Raises:
        OptionalDependencyError: Ray is not installed.
    """
    try:
        import ray
    except ImportError as e:
        raise OptionalDependencyError("ray", "--backend ray", "ray") from e
    return ray


def init_local_ray(num_cpus: int, temp_dir: str | None = None) -> None:
    """Starts a local Ray instance whose workers see this process's import path.

    So a generator defined outside the installed packages (``--generator mymod:fn``) imports in
    the workers too. On a real cluster, generator modules must be installed on the nodes.

    Args:
        num_cpus: CPUs Ray may use.
        temp_dir: Ray's session directory (keep it short: Unix socket paths are limited).
    """
    ray = require_ray()
    path = os.pathsep.join(p for p in sys.path if p)
    kw = {"_temp_dir": temp_dir} if temp_dir else {}
    ray.init(num_cpus=num_cpus, include_dashboard=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}}, **kw)  # fmt: skip


def _run_ray(units: Sequence[Unit], config: BuildConfig) -> Iterator[UnitOutcome | tuple]:
    ray = require_ray()
    if not ray.is_initialized():
        try:
            ray.init(address="auto")
        except (ConnectionError, RuntimeError, ValueError):
            init_local_ray(config.workers)
    remote = ray.remote(num_cpus=1)(build_unit)
    pending = {remote.remote(u, config): u for u in units}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        ref = done[0]
        u = pending.pop(ref)
        try:
            yield ray.get(ref)
        except Exception as e:  # reported per unit below
            yield (u, e)


def _acquire_lock(out: str) -> str:
    path = os.path.join(out, LOCK_NAME)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                with open(path) as f:
                    pid = int(f.read().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid) and pid != os.getpid():
                raise DatasetError(
                    f"another build (process {pid}) is writing to {out!r}; wait for it or stop it"
                ) from None
            os.remove(path)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return path
    raise DatasetError(f"cannot lock {out!r} for building")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(out: str) -> list[str]:
    """Deletes temporary files that an interrupted build left; returns their paths."""
    removed = []
    for d, _, files in os.walk(out):
        for name in files:
            if TMP_MARKER in name:
                p = os.path.join(d, name)
                os.remove(p)
                removed.append(p)
    return removed


def build_dataset(
    config: BuildConfig,
    progress: bool = True,
    overwrite: bool = False,
) -> Manifest:
    """Builds (or resumes) a dataset and writes its manifest.

    Args:
        config: the build arguments.
        progress: show a tqdm progress bar on stderr.
        overwrite: rebuild shards made with other arguments instead of refusing.

    Returns:
        The manifest written to ``config.out``.

    Raises:
        OptionalDependencyError: ``backend="ray"`` without Ray installed.
        BuildMismatchError: ``out`` holds shards made with other arguments (and not overwrite).
        DatasetError: some units failed (the others are kept; run again to retry).
    """
    if config.backend == "ray":
        require_ray()
    resolve_generator(config.generator)
    os.makedirs(config.out, exist_ok=True)
    lock = _acquire_lock(config.out)
    t0 = time.perf_counter()
    try:
        remove_stale_temporaries(config.out)
        units = plan_units(config)
        done: dict[Unit, ShardEntry] = {}
        todo = []
        for u in units:
            try:
                e = existing_entry(config, u)
            except BuildMismatchError:
                if not overwrite:
                    raise
                e = None
                path = os.path.join(config.out, u.shard_file)
                os.remove(sidecar_path(path))
            if e is None:
                todo.append(u)
            else:
                done[u] = e
        failures: list[tuple[Unit, BaseException]] = []
        bar = _progress(len(units), len(done), progress)
        accepted = sum(e.num_sequences for e in done.values())
        rejected = sum(e.num_rejected for e in done.values())
        runner = _run_ray if config.backend == "ray" else _run_local
        gen_seconds = 0.0
        for out in runner(todo, config):
            if isinstance(out, tuple):
                u, err = out
                failures.append((u, err))
                logger.warning("haoi data build: %s failed: %r", u.shard_file, err)
            else:
                done[out.unit] = out.entry
                accepted += out.entry.num_sequences
                rejected += out.entry.num_rejected
                gen_seconds += out.seconds
            if bar is not None:
                bar.update(1)
                bar.set_postfix(accepted=accepted, rejected=rejected, refresh=False)
        if bar is not None:
            bar.close()
        manifest = _manifest(config, units, done, failures, time.perf_counter() - t0, gen_seconds)
        save_manifest(config.out, manifest)
        if failures:
            names = ", ".join(f"{u.shard_file} ({type(e).__name__}: {e})" for u, e in failures)
            raise DatasetError(
                f"{len(failures)} of {len(units)} units failed: {names}; the other shards are "
                "complete; run the same command again to retry the failed ones"
            )
        return manifest
    finally:
        try:
            os.remove(lock)
        except OSError:
            pass


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="haoi data build", unit="shard", file=sys.stderr)


def _manifest(config: BuildConfig, units, done: dict, failures, seconds: float, gen_seconds: float
              ) -> Manifest:  # fmt: skip
    splits = {}
    for c in config.categories:
        inst = sorted({u.instance for u in units if u.category == c and u in done})
        if config.splits is None:
            splits[c] = assign_splits(c, inst, config.seed, config.split_fractions)
        else:  # the full build's assignment, restricted to the instances built
            built = set(inst)
            full = config.instance_splits(c)
            splits[c] = {k: [i for i in v if i in built] for k, v in full.items()}
    which = {(c, i): s for c, sp in splits.items() for s, ins in sp.items() for i in ins}
    entries = tuple(
        dataclasses.replace(done[u], split=which[(u.category, u.instance)])
        for u in units
        if u in done
    )
    build = config.to_dict()
    build["out"] = os.path.abspath(config.out)
    build["seconds"] = round(seconds, 3)
    build["generation_seconds_this_run"] = round(gen_seconds, 3)
    build["complete"] = not failures
    build["failed"] = [u.shard_file for u, _ in failures]
    build["created"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return Manifest(SCHEMA_VERSION, build, splits, entries, category_stats(entries))
