"""Dictionaries and pursuits from Python (issue 17): learn, save, load, sample, code."""

import os
import tempfile

import numpy as np
import pytest

import cloud_dictionary as cd


def disk(l=60, seed=2):
    rng = np.random.default_rng(seed)
    r, t = np.sqrt(rng.uniform(size=l)) * 0.95, rng.uniform(0, 2 * np.pi, size=l)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def test_a_learned_dictionary_saves_loads_and_samples():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(3000, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    points = v + 0.01 * rng.normal(size=v.shape)
    learned = cd.Dictionary.learn(points, training_patches=300, learning_iterations=2)
    assert learned.n_atoms == 25 and learned.coefficients.shape == (25, 25)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "dictionary.json")
        learned.save(path)
        loaded = cd.Dictionary.load(path)
    assert np.array_equal(loaded.coefficients, learned.coefficients)
    grid = disk()
    assert np.array_equal(loaded.sample(grid), learned.sample(grid))
    assert cd.Dictionary.from_json(learned.to_json()).n_atoms == 25
    with pytest.raises(cd.Error):
        loaded.sample(np.zeros((5, 3)))
    with pytest.raises(cd.Error):
        cd.Dictionary.load(os.path.join(tmp, "missing.json"))


def test_omp_and_lasso_code_sampled_atoms():
    dictionary = cd.Dictionary.axiomatic("cosine", 5)
    atoms = dictionary.sample(disk())
    truth = np.zeros(25)
    truth[[0, 4, 11]] = [1.0, -0.5, 0.25]
    signal = atoms @ truth
    code = cd.omp(atoms, signal, sparsity=3)
    assert set(code.support) == {0, 4, 11}
    assert np.allclose(code.dense(25), truth, atol=1e-9) and code.residual_norm < 1e-9
    exact = cd.lasso(atoms, signal, lam=0.01)
    fista = cd.lasso(atoms, signal, lam=0.01, algorithm="fista", max_iterations=100_000, tolerance=1e-12)
    objective = lambda c: 0.5 * c.residual_norm**2 + 0.01 * np.abs(c.values).sum()
    assert objective(exact) <= objective(fista) * (1 + 1e-9)
    with pytest.raises(cd.Error):
        cd.omp(atoms, signal[:-1], sparsity=3)  # one sample short
    with pytest.raises(cd.Error):
        cd.lasso(atoms, signal, lam=-1.0)
    with pytest.raises(cd.Error):
        cd.lasso(atoms, signal, lam=0.1, algorithm="admm")
    with pytest.raises(cd.Error):
        cd.Dictionary("wavelet", 3, np.eye(9))
