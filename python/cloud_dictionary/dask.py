"""Tiled runs on a Dask cluster, with the one-process run's output bit for bit.

A run is a :class:`~cloud_dictionary.TileJob`: this process buckets the input into tile
files in a folder the workers see (a shared file system; any local folder for a
``LocalCluster``) and fixes the global choices (noise level, radii, dictionary) once from
a bounded sample. Then, stage by stage, one task per tile runs on the cluster: it opens
the folder, reads its tile with a halo and the stages before it, and writes its results.
The small outcomes of a stage (how far each tile's points moved) are broadcast to the
next stage's tasks. This process finally writes the output in the input's order.

Tasks are pure: the same files give the same bytes, and results are written whole under
a temporary name and renamed. So when a worker is lost, Dask runs its tasks again and the
output is still identical to :func:`cloud_dictionary.io`'s one-process out-of-core run
(and to the in-memory run).

Needs ``dask`` and ``distributed`` (``pip install "dask[distributed]"``)::

    from distributed import Client, LocalCluster
    from cloud_dictionary import dask as cdd

    with Client(LocalCluster(n_workers=2, threads_per_worker=1)) as client:
        report = cdd.denoise_file("scan.ply", "denoised.ply", client=client)
"""

import os
import shutil
import tempfile
import time
import uuid
from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from . import Error, TileJob, _native, _params

__all__ = ["TiledReport", "denoise_array", "denoise_file"]


@dataclass(frozen=True)
class TiledReport:
    """The result of :func:`denoise_file` and :func:`denoise_array`."""

    points: Optional[np.ndarray]
    """The denoised points, ``(n, 3)`` float64 in input order (:func:`denoise_array`
    only; ``None`` for files)."""
    report: dict
    """The job's report (:meth:`cloud_dictionary.TileJob.finish`): noise, radii, tiles,
    ``load_factor`` (1 + the halos' overhead), ``halo_growths``, …"""
    tasks: int
    """Tile tasks: tiles × stages."""
    retried: int
    """Extra attempts of tile tasks (runs again after a lost worker)."""
    seconds: float
    """Wall time of the whole run, preparing and writing included."""
    prepare_seconds: float
    """Wall time of preparing (bucketing, the plan), in this process."""
    finish_seconds: float
    """Wall time of writing the output, in this process."""
    history: List[List[dict]]
    """Each task's outcome (:meth:`cloud_dictionary.TileJob.run_tile`: its time, its
    loads), stage by stage, tile by tile."""
    tile_points: List[int]
    """Each tile's points."""


def _set_threads(threads: Optional[int]) -> None:
    """Gives this process's work ``threads`` threads, if its pool is not made yet."""
    if threads is None:
        return
    try:
        _native.threads(threads)
    except Error:
        pass  # made already (by an earlier task): results do not depend on it


def _run_tile(folder, params, stage, tile, history, threads, before_task):
    """One tile task: opens the job and runs ``tile`` of ``stage``."""
    _set_threads(threads)
    with open(os.path.join(folder, "attempts"), "a") as log:
        log.write(f"{stage} {tile} {os.getpid()}\n")
    if before_task is not None:
        before_task(folder, stage, tile)
    return TileJob.open(folder, **params).run_tile(stage, tile, history)


def _client(client):
    if client is not None:
        return client
    try:
        from distributed import get_client
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError('cloud_dictionary.dask needs "dask[distributed]"') from e
    return get_client()


def denoise_file(
    input,
    output,
    *,
    client=None,
    folder=None,
    points_per_tile: Optional[int] = None,
    keep_folder: bool = False,
    threads_per_task: Optional[int] = 1,
    progress: Optional[Callable[[int, int, int, int], None]] = None,
    before_task: Optional[Callable[[str, int, int], None]] = None,
    **params,
) -> TiledReport:
    """Denoises the point file ``input`` (XYZ or binary PLY) into ``output`` (the same
    format, everything else the input holds kept, in its order) on the Dask cluster of
    ``client`` (default: the current client).

    folder: where the tile files go (it must be new or empty and seen by every worker);
        default: a new folder beside ``output``, removed at the end unless
        ``keep_folder``. About 100 bytes per point.
    points_per_tile: about this many points per tile; a task's memory grows with it, the
        halos' overhead (``report["load_factor"] - 1``) shrinks. Default: chosen from
        the plan (500,000, or up to 2,000,000 where the halos are wide;
        ``report["points_per_tile"]``).
    threads_per_task: the threads each worker process's work uses (set by its first
        task; ``None`` leaves the worker's default, one per core). Results do not depend
        on it.
    progress: called as ``progress(stage, stages, done, total)`` after each task.
    before_task: called in the worker as ``before_task(folder, stage, tile)`` before each
        task's work, e.g. to inject a fault in a test.
    params: the keywords of :func:`cloud_dictionary.denoise`.

    Raises :class:`cloud_dictionary.Error` for bad input or parameters, with the crate's
    message (a task's error is raised here).
    """
    start = time.perf_counter()
    _params(**params)  # bad keywords fail before any work
    client = _client(client)
    from distributed import as_completed

    made = folder is None
    if made:
        beside = os.path.dirname(os.path.abspath(str(output)))
        folder = os.path.join(beside, f"cloud-dictionary-dask-{uuid.uuid4().hex[:12]}")
    folder = os.path.abspath(str(folder))
    try:
        job = TileJob.prepare(input, folder, points_per_tile, **params)
        prepared = time.perf_counter() - start
        token = uuid.uuid4().hex[:12]
        sizes = job.tile_points
        history: List[List[dict]] = []
        for stage in range(1, job.stages + 1):
            [past] = client.scatter([history], broadcast=True, hash=False)
            futures = {
                client.submit(
                    _run_tile,
                    folder,
                    params,
                    stage,
                    tile,
                    past,
                    threads_per_task,
                    before_task,
                    key=f"cloud-dictionary-{token}-stage-{stage}-tile-{tile}",
                    # The largest tiles first: the stage's last tasks are short.
                    priority=sizes[tile],
                    retries=0,
                ): tile
                for tile in range(job.tiles)
            }
            outcomes: List[Optional[dict]] = [None] * job.tiles
            for done, future in enumerate(as_completed(futures), start=1):
                outcomes[futures[future]] = future.result()
                if progress is not None:
                    progress(stage, job.stages, done, job.tiles)
            history.append(outcomes)
            job.prune(stage)
        finishing = time.perf_counter()
        report = job.finish(output, history)
        finished = time.perf_counter() - finishing
        with open(os.path.join(folder, "attempts")) as log:
            attempts = [tuple(line.split()[:2]) for line in log if line.strip()]
        return TiledReport(
            points=None,
            report=report,
            tasks=job.tiles * job.stages,
            retried=len(attempts) - len(set(attempts)),
            seconds=time.perf_counter() - start,
            prepare_seconds=prepared,
            finish_seconds=finished,
            history=history,
            tile_points=sizes,
        )
    finally:
        if not keep_folder:
            _remove(folder, made)


def _remove(folder: str, itself: bool) -> None:
    """Removes what a run wrote in ``folder`` (it was new or empty), and the folder
    itself if the run made it."""
    if itself:
        shutil.rmtree(folder, ignore_errors=True)
    elif os.path.isdir(folder):
        for name in os.listdir(folder):
            path = os.path.join(folder, name)
            shutil.rmtree(path, ignore_errors=True) if os.path.isdir(path) else os.remove(path)


def _blocks(points, rows: int):
    """``points`` (a NumPy or Dask ``(n, 3)`` array) in blocks of about ``rows`` rows."""
    if hasattr(points, "blocks") and hasattr(points, "numblocks"):  # a Dask array
        points = points.rechunk({1: 3})
        for i in range(points.numblocks[0]):
            yield np.asarray(points.blocks[i].compute())
    else:
        for start in range(0, points.shape[0], rows):
            yield points[start : start + rows]


def _write_ply(path: str, points) -> None:
    """Writes ``points`` as a binary little-endian PLY of doubles, checked block by block."""
    n = points.shape[0]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        row = 0
        for block in _blocks(points, 1 << 20):
            bad = ~np.isfinite(block).all(axis=1)
            if bad.any():
                first = row + int(np.argmax(bad))
                raise Error(f"points must be finite: row {first} is {np.asarray(block[first - row]).tolist()}")
            np.ascontiguousarray(block, dtype="<f8").tofile(f)
            row += block.shape[0]


def _read_ply(path: str) -> np.ndarray:
    """The points of a PLY :func:`_write_ply` wrote (the run writes the input's layout)."""
    with open(path, "rb") as f:
        head = f.read(4096)
    end = head.index(b"end_header\n") + len(b"end_header\n")
    return np.fromfile(path, dtype="<f8", offset=end).reshape(-1, 3)


def denoise_array(
    points,
    *,
    client=None,
    folder=None,
    points_per_tile: Optional[int] = None,
    threads_per_task: Optional[int] = 1,
    progress: Optional[Callable[[int, int, int, int], None]] = None,
    before_task: Optional[Callable[[str, int, int], None]] = None,
    **params,
) -> TiledReport:
    """Denoises ``points``, an ``(n, 3)`` float64 NumPy or Dask array (any strides or
    chunks), on the Dask cluster of ``client``, as :func:`denoise_file` does with a file
    of them: the result's ``points`` are :func:`cloud_dictionary.denoise`'s bit for bit.
    The points go through a binary PLY file in ``folder`` (default: a new temporary
    folder, removed at the end; it must be seen by every worker). The other keywords are
    :func:`denoise_file`'s.

    Raises ``TypeError`` for an array that is not float64 and
    :class:`cloud_dictionary.Error` for a wrong shape, NaN or infinite values, or bad
    parameters.
    """
    _params(**params)
    if not hasattr(points, "shape") or not hasattr(points, "dtype"):
        raise TypeError(f"points must be a NumPy or Dask array, got {type(points).__name__}")
    if points.dtype != np.float64:
        raise TypeError(f"points must be float64, got {points.dtype}")
    if len(points.shape) != 2 or points.shape[1] != 3:
        raise Error(f"points must have shape (n, 3), got {tuple(points.shape)}")
    made = folder is None
    folder = os.path.abspath(str(folder)) if folder is not None else tempfile.mkdtemp(prefix="cloud-dictionary-")
    os.makedirs(folder, exist_ok=True)
    if os.listdir(folder):
        raise Error(f"folder {folder} must be empty (a run writes over nothing)")
    try:
        source, target = os.path.join(folder, "input.ply"), os.path.join(folder, "output.ply")
        _write_ply(source, points)
        result = denoise_file(
            source,
            target,
            client=client,
            folder=os.path.join(folder, "job"),
            points_per_tile=points_per_tile,
            threads_per_task=threads_per_task,
            progress=progress,
            before_task=before_task,
            **params,
        )
        out = _read_ply(target)
        return TiledReport(**{**result.__dict__, "points": out})
    finally:
        _remove(folder, made)
