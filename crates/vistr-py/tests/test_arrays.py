"""The numpy boundary: every refusal names what was expected, memory order never changes a
result, bool and uint8 masks are the same masks."""

import re

import numpy as np
import pytest

import vistr
from vistr._vistr import _mask_roundtrip


@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (4, 64), (5, 70), (3, 130), (2, 640), (480, 640)])
def test_packing_matches_numpy(shape):
    rng = np.random.default_rng(sum(shape))
    bools = rng.random(shape) < 0.4
    assert np.array_equal(_mask_roundtrip(bools), bools)
    # Any non-zero byte is foreground, whatever its bits.
    bytes_ = rng.choice(np.array([0, 1, 2, 4, 16, 128, 255], dtype=np.uint8), size=shape)
    assert np.array_equal(_mask_roundtrip(bytes_), bytes_ != 0)


def test_fortran_ordered_and_strided_masks_are_copied_not_transposed():
    rng = np.random.default_rng(1)
    c = rng.random((40, 70)) < 0.5
    for other in [np.asfortranarray(c), c.T.copy().T, np.repeat(c, 2, axis=1)[:, ::2]]:
        assert not other.flags.c_contiguous
        assert np.array_equal(_mask_roundtrip(other), c)
    # A list is an array-like like any other.
    assert np.array_equal(_mask_roundtrip(c.tolist()), c)


def test_mask_dtypes_and_shapes_are_refused_with_the_expected_shape():
    with pytest.raises(ValueError, match=re.escape("mask: expected a bool or uint8 array of shape (H, W), got dtype float64")):
        _mask_roundtrip(np.zeros((4, 4)))
    with pytest.raises(ValueError, match=re.escape("expected a bool or uint8 array of shape (H, W), got shape (2, 3, 4)")):
        _mask_roundtrip(np.zeros((2, 3, 4), dtype=bool))
    with pytest.raises(ValueError, match="got dtype int64"):
        _mask_roundtrip(np.zeros((4, 4), dtype=np.int64))


def synthetic(frames=120, h=24, w=32, joints=2, seed=0):
    """Masks of a bar whose length and height follow the angles."""
    rng = np.random.default_rng(seed)
    angles = np.stack([np.sin(np.arange(frames) / 9.0), np.cos(np.arange(frames) / 13.0)], axis=1)[:, :joints]
    masks = np.zeros((frames, h, w), dtype=bool)
    for k, (a, b) in enumerate(angles):
        masks[k, 4 : 12 + int(6 * b), 2 : 16 + int(12 * a)] = True
    masks ^= rng.random(masks.shape) < 0.01
    return masks, angles


def test_tensor_regression_refusals_name_the_expected_shape():
    masks, angles = synthetic()
    with pytest.raises(ValueError, match=re.escape("angles: expected a float array of shape (120, J), got shape (119, 2) (T is 119, expected 120)")):
        vistr.TensorRegression.fit(masks, angles[:-1])
    with pytest.raises(ValueError, match=re.escape("masks: expected a bool or uint8 array of shape (T, H, W), got shape (24, 32)")):
        vistr.TensorRegression.fit(masks[0], angles)
    with pytest.raises(ValueError, match=re.escape("angles: expected a float array of shape (120, J), got dtype <U1")):
        vistr.TensorRegression.fit(masks, np.full((120, 2), "a"))
    with pytest.raises(ValueError, match="got dtype bool"):
        vistr.TensorRegression.fit(masks, angles > 0)
    model = vistr.TensorRegression.fit(masks, angles)
    with pytest.raises(ValueError, match=re.escape("masks: expected a bool or uint8 array of shape (T, 24, 32), got shape (3, 24, 31) (W is 31, expected 32)")):
        model.predict(masks[:3, :, :31])
    with pytest.raises(ValueError, match=re.escape("masks: expected a bool or uint8 array of shape (24, 32), got shape (20, 32)")):
        model.predict(masks[0, :20])


def test_memory_order_and_dtypes_do_not_change_a_fit():
    masks, angles = synthetic()
    want = vistr.TensorRegression.fit(masks, angles).predict(masks)
    variants = [
        (np.asfortranarray(masks), np.asfortranarray(angles)),
        (masks.astype(np.uint8) * 255, angles),
        (np.ascontiguousarray(masks.transpose(0, 2, 1)).transpose(0, 2, 1), angles.T.copy().T),
    ]
    for m, a in variants:
        assert not (m.flags.c_contiguous and a.flags.c_contiguous) or m.dtype == np.uint8
        got = vistr.TensorRegression.fit(m, a).predict(m)
        assert np.array_equal(got, want)
    # float32 and integer angles are converted to float64, as numpy would convert them.
    for a in [angles.astype(np.float32), np.round(angles * 10).astype(np.int32)]:
        got = vistr.TensorRegression.fit(masks, a).predict(masks)
        assert np.array_equal(got, vistr.TensorRegression.fit(masks, a.astype(np.float64)).predict(masks))


def test_residuals_are_refused_with_the_expected_shape():
    with pytest.raises(ValueError, match=re.escape("residuals: expected a float array of shape (N, T, J) or a list of (T, J) arrays, got shape (5, 3)")):
        vistr.Mvgp.fit(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=re.escape("residuals[1]: expected a float array of shape (T, 3), got shape (10, 2) (J is 2, expected 3)")):
        vistr.IidGaussian.fit([np.zeros((10, 3)), np.zeros((10, 2))])
    with pytest.raises(ValueError, match=re.escape("sigma: expected a float array of shape (2, 2), got shape (3, 3)")):
        vistr.Mvgp(np.zeros((10, 2)), np.eye(3), 3.0, 0.1)
    model = vistr.Mvgp(np.zeros((10, 2)), np.eye(2), 3.0, 0.1)
    with pytest.raises(ValueError, match=re.escape("residual: expected a float array of shape (2,), got shape (3,)")):
        model.one_step().step(np.zeros(3))
    # Fortran-ordered cycles score as C-ordered ones.
    cycle = np.random.default_rng(0).standard_normal((10, 2))
    assert model.score_cycle(np.asfortranarray(cycle))["mahalanobis"].tolist() == model.score_cycle(cycle)["mahalanobis"].tolist()


def test_rust_errors_keep_their_messages():
    with pytest.raises(vistr.VistrError, match="alpha"):
        vistr.chi2_threshold(1.5, 3)
    assert issubclass(vistr.VistrError, ValueError)
    with pytest.raises(ValueError, match="family"):
        vistr.Mvgp.fit(np.zeros((3, 10, 2)), family="rbf")
    with pytest.raises(vistr.VistrError):
        vistr.Mvgp.fit(np.zeros((1, 10, 2)))
