"""Tiled runs on Dask (issue 17): two worker processes give the one-process run's output
bit for bit, also when a worker is killed mid-run; bad input gives a clear exception."""

import os
import signal
import subprocess
import tempfile

import numpy as np
import pytest

import cloud_dictionary as cd

distributed = pytest.importorskip("distributed", reason='needs "dask[distributed]" (CI installs it)')
cdd = pytest.importorskip("cloud_dictionary.dask")

QUICK = dict(training_patches=300, learning_iterations=2)


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


def bumpy(n=8000, sigma=0.01, seed=3):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    r = 1 + 0.1 * np.sin(3 * v[:, 0]) * np.cos(2 * v[:, 1])
    return r[:, None] * v + sigma * rng.normal(size=v.shape)


def test_an_array_on_two_worker_processes_is_the_in_memory_run_bit_for_bit(client):
    noisy = bumpy()
    seen = []
    result = cdd.denoise_array(
        noisy, client=client, points_per_tile=1500, progress=lambda *a: seen.append(a), **QUICK
    )
    assert result.report["tiles"] >= 4, result.report
    assert result.tasks == result.report["tiles"] * 3 and len(seen) == result.tasks
    assert result.retried == 0
    assert [len(s) for s in result.history] == [result.report["tiles"]] * 3
    assert sum(result.tile_points) == len(noisy)
    assert 1 < result.report["load_factor"] < 10
    assert np.array_equal(result.points, cd.denoise(noisy, **QUICK).points)


def test_a_dask_array_and_a_strided_array_give_the_same_points(client):
    import dask.array as da

    noisy = bumpy(4000)
    expected = cd.denoise(noisy, **QUICK).points
    chunked = da.from_array(noisy, chunks=(700, 3))
    assert np.array_equal(cdd.denoise_array(chunked, client=client, points_per_tile=1500, **QUICK).points, expected)
    wide = np.zeros((4000, 6))
    wide[:, ::2] = noisy
    strided = wide[:, ::2]
    assert not strided.flags.c_contiguous
    assert np.array_equal(cdd.denoise_array(strided, client=client, points_per_tile=1500, **QUICK).points, expected)


def test_a_worker_killed_mid_run_changes_nothing(client):
    noisy = bumpy(6000, seed=5)

    def kill_once(folder, stage, tile):
        marker = os.path.join(folder, "killed")
        if stage == 2 and tile == 1 and not os.path.exists(marker):
            open(marker, "w").close()
            os.kill(os.getpid(), signal.SIGKILL)

    result = cdd.denoise_array(noisy, client=client, points_per_tile=1500, before_task=kill_once, **QUICK)
    assert result.retried >= 1, result
    assert np.array_equal(result.points, cd.denoise(noisy, **QUICK).points)


def test_a_file_keeps_its_columns_and_equals_the_command_line(client):
    cli = os.environ.get("CLOUD_DICTIONARY_CLI")
    if not cli:
        pytest.skip("set CLOUD_DICTIONARY_CLI to the cloud-dictionary binary (CI does) to compare with it")
    noisy = bumpy(5000, seed=8) + np.array([1000.25, -20.5, 3.0])
    with tempfile.TemporaryDirectory() as tmp:
        source = os.path.join(tmp, "scan.xyz")
        with open(source, "w") as f:
            f.write("# x y z intensity\n")
            for i, p in enumerate(noisy):
                f.write(" ".join(repr(float(x)) for x in p) + f" {i % 97}\n")
        ours, theirs = os.path.join(tmp, "dask.xyz"), os.path.join(tmp, "cli.xyz")
        report = cdd.denoise_file(source, ours, client=client, points_per_tile=1200, **QUICK).report
        assert report["points"] == 5000
        args = ["--training-patches", "300", "--learning-iterations", "2", "-q"]
        subprocess.run([cli, "denoise", source, "-o", theirs, *args], check=True)
        with open(ours, "rb") as a, open(theirs, "rb") as b:
            assert a.read() == b.read()
        assert sorted(os.listdir(tmp)) == ["cli.xyz", "dask.xyz", "scan.xyz"], "the job's folder is removed"


def test_the_bunny_equals_the_command_line():
    cli = os.environ.get("CLOUD_DICTIONARY_CLI")
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
    data = os.environ.get("CLOUD_DICTIONARY_DATA", os.path.join(root, "..", "shared", "data"))
    bunny = os.path.join(data, "stanford-bunny", "bun_zipper.ply")
    if not cli or not os.path.exists(bunny):
        pytest.skip(f"needs CLOUD_DICTIONARY_CLI and {bunny} (set CLOUD_DICTIONARY_DATA); skipped")
    # The vertices of the ASCII PLY (which does not stream) as an XYZ file both runs read.
    points = np.loadtxt(bunny, skiprows=12, max_rows=35947, usecols=(0, 1, 2))
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0", silence_logs=40)
    with distributed.Client(cluster) as client, tempfile.TemporaryDirectory() as tmp:
        source = os.path.join(tmp, "bunny.xyz")
        np.savetxt(source, points, fmt="%.17g")
        ours, theirs = os.path.join(tmp, "dask.xyz"), os.path.join(tmp, "cli.xyz")
        result = cdd.denoise_file(source, ours, client=client, points_per_tile=10_000)
        assert result.report["tiles"] >= 3 and result.report["points"] == 35947
        subprocess.run([cli, "denoise", source, "-o", theirs, "-q"], check=True)
        with open(ours, "rb") as a, open(theirs, "rb") as b:
            assert a.read() == b.read()
    cluster.close()


def test_bad_input_gives_a_clear_exception(client):
    noisy = bumpy(2000)
    with pytest.raises(TypeError, match="float64"):
        cdd.denoise_array(noisy.astype(np.float32), client=client)
    with pytest.raises(TypeError):
        cdd.denoise_array(noisy.tolist(), client=client)
    with pytest.raises(cd.Error, match="shape"):
        cdd.denoise_array(noisy[:, :2].copy(), client=client)
    bad = noisy.copy()
    bad[1234, 1] = np.nan
    with pytest.raises(cd.Error, match="row 1234"):
        cdd.denoise_array(bad, client=client)
    with pytest.raises(TypeError):
        cdd.denoise_array(noisy, client=client, no_such_keyword=1)
    with pytest.raises(cd.Error):
        cdd.denoise_array(noisy, client=client, passes=0)
    with pytest.raises(cd.Error, match="points_per_tile"):
        cdd.denoise_array(noisy, client=client, points_per_tile=0)
    with tempfile.TemporaryDirectory() as tmp:
        open(os.path.join(tmp, "theirs.txt"), "w").close()
        with pytest.raises(cd.Error, match="empty"):
            cdd.denoise_array(noisy, client=client, folder=tmp)
        assert os.listdir(tmp) == ["theirs.txt"], "nothing of theirs is touched"
        with pytest.raises(cd.Error):
            cdd.denoise_file(os.path.join(tmp, "missing.xyz"), os.path.join(tmp, "out.xyz"), client=client)


def test_a_tile_job_refuses_steps_out_of_order_and_damaged_outcomes():
    noisy = bumpy(3000)
    with tempfile.TemporaryDirectory() as tmp:
        source = os.path.join(tmp, "in.xyz")
        np.savetxt(source, noisy, fmt="%.17g")
        job = cd.TileJob.prepare(source, os.path.join(tmp, "job"), 1000, **QUICK)
        assert job.stages == 3 and sum(job.tile_points) == 3000 and job.noise > 0
        assert job.points_per_tile == 1000 and job.predicted_overhead > 0
        auto = cd.TileJob.prepare(source, os.path.join(tmp, "auto"), None, **QUICK)
        assert (auto.tiles, auto.points_per_tile, auto.predicted_overhead) == (1, 500_000, 0.0)
        with pytest.raises(cd.Error, match="history"):
            job.run_tile(2, 0, [])
        with pytest.raises(cd.Error, match="parameters"):
            cd.TileJob.open(os.path.join(tmp, "job"), seed=9, **QUICK)
        first = [job.run_tile(1, t, []) for t in range(job.tiles)]
        damaged = dict(first[0], moved=float("nan"))
        with pytest.raises(cd.Error, match="moved"):
            job.run_tile(2, 0, [[damaged] + first[1:]])
        with pytest.raises(cd.Error, match="lacks"):
            job.run_tile(2, 0, [[{"moved": 0.0}] + first[1:]])
        history = [first]
        for stage in (2, 3):
            history.append([cd.TileJob.open(os.path.join(tmp, "job"), **QUICK).run_tile(stage, t, history) for t in range(job.tiles)])
        report = job.finish(os.path.join(tmp, "out.xyz"), history)
        assert report["points"] == 3000
        assert report["points_per_tile"] == 1000 and report["predicted_overhead"] == job.predicted_overhead
        assert np.array_equal(np.loadtxt(os.path.join(tmp, "out.xyz")), cd.denoise(noisy, **QUICK).points)
