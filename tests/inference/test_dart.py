"""DART disturbance covariance (2.8) against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.inference.dart import dart_covariance

STATES = np.zeros((3, 1))
LABELS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
PRED = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
# errors e = π − a*: (1, 1), (0, 1), (1, −1) ⇒ Σ = (1/3) Σ e eᵀ = [[2, 0], [0, 3]] / 3
EXPECTED = np.array([[2.0, 0.0], [0.0, 3.0]]) / 3


class ConstantPolicy:
    def predict(self, s):
        return np.ones((len(s), 2)), np.zeros((len(s), 2))


def test_hand_computed_covariance_from_predictions_and_from_a_policy():
    np.testing.assert_allclose(dart_covariance(PRED, STATES, LABELS), EXPECTED)
    np.testing.assert_allclose(dart_covariance(ConstantPolicy(), STATES, LABELS), EXPECTED)


def test_off_diagonal_term():
    cov = dart_covariance(np.array([[1.0, 1.0], [-1.0, -1.0]]), np.zeros((2, 1)), np.zeros((2, 2)))
    np.testing.assert_allclose(cov, [[1.0, 1.0], [1.0, 1.0]])


def test_optional_scaling_to_a_total_error():
    cov = dart_covariance(PRED, STATES, LABELS, alpha=0.5, horizon=10)
    np.testing.assert_allclose(np.trace(cov), 0.05)  # tr Σ = α / T
    np.testing.assert_allclose(cov, EXPECTED * 0.5 / (10 * 5 / 3))


def test_bad_input():
    with pytest.raises(ValueError, match="labels"):
        dart_covariance(PRED, STATES, LABELS[:2])
    with pytest.raises(ValueError, match="policy_or_predictions"):
        dart_covariance(PRED[:, :1], STATES, LABELS)
    with pytest.raises(ValueError, match="horizon"):
        dart_covariance(PRED, STATES, LABELS, alpha=1.0)
    with pytest.raises(ValueError, match="trace"):
        dart_covariance(LABELS, STATES, LABELS, alpha=1.0, horizon=5)
