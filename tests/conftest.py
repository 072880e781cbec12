"""Strict numerics for every test, and shared fixtures."""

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
