"""The Python package (issue 17): NumPy in and out, the crate's results, clear errors."""

import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import cloud_dictionary as cd

QUICK = dict(training_patches=300, learning_iterations=2)


def sphere(n=3000, sigma=0.01, seed=1):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return v, v + sigma * rng.normal(size=v.shape)


def test_a_noisy_sphere_is_denoised_with_the_automatic_estimates():
    clean, noisy = sphere()
    result = cd.denoise(noisy, **QUICK)
    assert result.points.shape == (3000, 3) and result.points.dtype == np.float64
    assert 0.007 < result.noise < 0.014, result.noise
    before = np.abs(np.linalg.norm(noisy, axis=1) - 1).mean()
    after = np.abs(np.linalg.norm(result.points, axis=1) - 1).mean()
    assert after < before / 2, (before, after)
    assert result.coverage.shape == (3000,) and result.normals is None
    assert len(result.mean_code_sizes) == 2 and result.refine_radius is not None
    assert abs(cd.estimated_noise(noisy) - result.noise) < 1e-12
    stages = ["estimate", "learn", "extract", "code", "average", "relax", "outliers"]
    assert sorted(result.stage_seconds) == sorted(stages)
    assert all(result.stage_seconds[s] > 0 for s in stages)
    assert sum(result.stage_seconds.values()) <= result.seconds


def test_far_strays_are_flagged_and_kept():
    _, noisy = sphere()
    strays = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, -1.8]])
    result = cd.denoise(np.vstack([noisy, strays]), **QUICK)
    assert result.outliers.dtype == np.bool_ and result.outliers.shape == (3002,)
    assert list(np.flatnonzero(result.outliers)) == [3000, 3001]
    assert result.points.shape == (3002, 3)
    assert cd.denoise(noisy, outliers=False, **QUICK).outliers is None


def test_one_sheet_patches_keep_two_close_sheets_apart():
    # Two sheets 0.05 apart at noise 0.01 (five σ): whole balls pull them together.
    rng = np.random.default_rng(3)
    xy = rng.uniform(size=(4000, 2))
    z = np.where(np.arange(4000) % 2 == 0, 0.0, 0.05) + 0.01 * rng.normal(size=4000)
    noisy = np.c_[xy, z]
    inner = np.all((xy > 0.1) & (xy < 0.9), axis=1)

    def error(**keywords):
        out = cd.denoise(noisy, noise=0.01, **QUICK, **keywords).points
        return np.mean(np.minimum(np.abs(out[inner, 2]), np.abs(out[inner, 2] - 0.05)) ** 2)

    one_sheet, whole = error(), error(one_sheet=False)
    assert one_sheet < 0.5 * whole, (one_sheet, whole)


def test_normals_are_unit_and_point_outward():
    _, noisy = sphere()
    result = cd.denoise(noisy, normals=True, **QUICK)
    assert result.normals.shape == (3000, 3)
    assert np.allclose(np.linalg.norm(result.normals, axis=1), 1.0)
    assert (np.einsum("ij,ij->i", result.normals, result.points) > 0).all()


def test_strided_arrays_give_the_same_result_as_contiguous_ones():
    _, noisy = sphere()
    wide = np.zeros((3000, 6))
    wide[:, ::2] = noisy
    strided = wide[:, ::2]
    assert not strided.flags["C_CONTIGUOUS"]
    a = cd.denoise(noisy, **QUICK).points
    b = cd.denoise(strided, **QUICK).points
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "points, error",
    [
        (np.zeros((10, 2)), cd.Error),  # not (n, 3)
        (np.array([[0.0, 0.0, np.nan]] * 50), cd.Error),  # NaN
        (np.zeros((0, 3)), cd.Error),  # empty
        (np.zeros((50, 3), dtype=np.int64), TypeError),  # not float64
        (np.zeros(30), TypeError),  # one-dimensional
        ([[0.0, 0.0, 0.0]], TypeError),  # not an array
    ],
)
def test_bad_input_raises_a_clear_exception(points, error):
    with pytest.raises(error):
        cd.denoise(points)


@pytest.mark.parametrize(
    "keywords",
    [dict(dictionary="wavelets"), dict(radius=-1.0), dict(noise=float("nan")), dict(passes=0), dict(atoms=0)],
)
def test_bad_parameters_raise_the_crates_message(keywords):
    _, noisy = sphere(500)
    with pytest.raises(cd.Error) as caught:
        cd.denoise(noisy, **keywords)
    assert str(caught.value)


def run_script(code, env):
    return subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, check=True, capture_output=True)


def test_the_same_bytes_on_one_and_two_threads():
    with tempfile.TemporaryDirectory() as tmp:
        outputs = []
        for threads in ("1", "2"):
            path = os.path.join(tmp, f"{threads}.npy")
            run_script(
                "import numpy as np, cloud_dictionary as cd\n"
                "rng = np.random.default_rng(1)\n"
                "v = rng.normal(size=(3000, 3)); v /= np.linalg.norm(v, axis=1)[:, None]\n"
                "noisy = v + 0.01 * rng.normal(size=v.shape)\n"
                f"np.save({path!r}, cd.denoise(noisy, training_patches=300, learning_iterations=2).points)\n",
                {"RAYON_NUM_THREADS": threads},
            )
            outputs.append(np.load(path))
        assert np.array_equal(outputs[0], outputs[1])


def test_the_same_points_as_the_command_line():
    cli = os.environ.get("CLOUD_DICTIONARY_CLI")
    if not cli:
        pytest.skip("set CLOUD_DICTIONARY_CLI to the cloud-dictionary binary (CI does) to compare with it")
    _, noisy = sphere()
    with tempfile.TemporaryDirectory() as tmp:
        source, output = os.path.join(tmp, "noisy.xyz"), os.path.join(tmp, "out.xyz")
        np.savetxt(source, noisy, fmt="%.17g")
        subprocess.run(
            [cli, "denoise", source, "-o", output, "--training-patches", "300", "--learning-iterations", "2", "-q"],
            check=True,
        )
        from_cli = np.loadtxt(output)
        from_python = cd.denoise(np.loadtxt(source), **QUICK).points
    assert np.array_equal(from_cli, from_python)


def test_threads_can_be_asked_then_set_before_any_work():
    run_script(
        "import cloud_dictionary as cd\n"
        "assert cd.threads() >= 1\n"
        "assert cd.threads(1) == 1\n"
        "assert cd.threads() == 1\n",
        {},
    )


def test_radius_and_points_per_patch_are_exclusive():
    _, noisy = sphere(500)
    with pytest.raises(cd.Error):
        cd.denoise(noisy, radius=0.2, points_per_patch=50)


def test_patches_per_point_thins_the_centres_of_dense_clouds():
    # 20,000 points at noise 0.01: the refinement's balls hold far more than 100 points.
    clean, noisy = sphere(n=20000, sigma=0.01, seed=4)
    thinned = cd.denoise(noisy, relax=False, **QUICK)
    every = cd.denoise(noisy, relax=False, patches_per_point=0, refine_patches_per_point=0, **QUICK)
    error = lambda r: np.abs(np.linalg.norm(r.points, axis=1) - 1).mean()
    assert error(thinned) < 1.1 * error(every), (error(thinned), error(every))
    # Fewer centres: each point lies in fewer patches.
    assert thinned.coverage.mean() < 0.8 * every.coverage.mean()
    assert (thinned.coverage > 0).all()
    with pytest.raises((OverflowError, TypeError, cd.Error)):
        cd.denoise(noisy, patches_per_point=-1)
    with pytest.raises((OverflowError, TypeError, cd.Error)):
        cd.denoise(noisy, refine_patches_per_point=-1)
