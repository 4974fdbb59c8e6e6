"""Normalised RMS error (Eq. 28)."""

from __future__ import annotations

import numpy as np
import pytest

from lsss_opt import InputError, normalized_rms_error


def test_known_values():
    reference = np.array([3.0, 4.0])
    assert normalized_rms_error(reference, reference) == 0.0
    assert normalized_rms_error(reference, np.zeros(2)) == pytest.approx(1.0)
    assert normalized_rms_error(reference, 1.1 * reference) == pytest.approx(0.1)
    assert normalized_rms_error(reference, np.array([3.0, 3.0])) == pytest.approx(1 / 5)


def test_columns_are_separate():
    reference = np.array([[1.0, 2.0], [1.0, 2.0]])
    errors = normalized_rms_error(reference, reference * np.array([1.5, 1.0]))
    assert np.allclose(errors, [0.5, 0.0])


def test_rejections():
    with pytest.raises(InputError, match="response"):
        normalized_rms_error(np.ones(3), np.ones(4))
    with pytest.raises(InputError, match="reference"):
        normalized_rms_error(np.zeros(3), np.ones(3))
