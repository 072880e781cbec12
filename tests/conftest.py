"""Strict numerics for every test, and shared fixtures."""

import os

import jax
import numpy as np
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_enable_x64", True)  # float64 available; tests pick dtypes explicitly

import dlgjk_jax  # noqa: E402


@pytest.fixture(scope="session")
def robot():
    return dlgjk_jax.load_robot("four_arm")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session", autouse=True)
def compilation_cache(tmp_path_factory):
    """One persistent XLA compilation cache for the session and the notebook kernels it
    starts (they inherit the environment): identical kernels compile once."""
    path = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(tmp_path_factory.mktemp("xla"))
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    jax.config.update("jax_compilation_cache_dir", path)
    return path
