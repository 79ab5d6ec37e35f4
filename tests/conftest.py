"""Shared fixtures: the paper's hand, the Allegro hand and the egg, built once per session."""

from __future__ import annotations

import numpy as np
import pytest

from hand_models import Egg
from stratopt.kinematics.hand import Hand


@pytest.fixture(scope="session")
def paper_hand() -> Hand:
    return Hand.paper()


@pytest.fixture(scope="session")
def symmetric_paper_hand() -> Hand:
    """The paper's hand with every joint in [-pi, pi] (the ranges the issue's facts use)."""
    import math

    return Hand.paper(lower=-math.pi, upper=math.pi)


@pytest.fixture(scope="session")
def allegro_hand() -> Hand:
    return Hand.allegro()


@pytest.fixture(scope="session")
def egg() -> Egg:
    return Egg()


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (QR of a Gaussian matrix with sign fix)."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q @ np.diag(np.sign(np.diag(R)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def central_difference(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f: R^n -> R^m at x, shape (m, n)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)
