"""The tensor regression from Python: data drawn from a bilinear model made with numpy are
fitted exactly, and predictions match one by one and in a batch."""

import numpy as np

import vistr


def bilinear_data(frames=300, h=12, w=10, joints=3, seed=4):
    rng = np.random.default_rng(seed)
    b_h = rng.standard_normal((joints, h))
    b_w = rng.standard_normal(w)
    b = rng.standard_normal(joints)
    masks = rng.random((frames, h, w)) < 0.5
    angles = np.einsum("jh,thw,w->tj", b_h, masks.astype(float), b_w) + b
    return masks, angles


def test_a_bilinear_model_is_recovered():
    masks, angles = bilinear_data()
    model = vistr.TensorRegression.fit(masks, angles, rank_h="full", rank_w="full")
    assert model.report["converged"]
    assert (model.height, model.width, model.joints, model.terms) == (12, 10, 3, 1)
    assert np.max(np.abs(model.predict(masks) - angles)) < 1e-6
    # New masks from the same model.
    new, want = bilinear_data(frames=20, seed=5)
    rng = np.random.default_rng(4)
    b_h, b_w, b = rng.standard_normal((3, 12)), rng.standard_normal(10), rng.standard_normal(3)
    want = np.einsum("jh,thw,w->tj", b_h, new.astype(float), b_w) + b
    assert np.max(np.abs(model.predict(new) - want)) < 1e-6
    # The coefficients, up to the scale moved between B_h and the unit-norm B_w.
    assert np.isclose(np.linalg.norm(model.b_w()), 1.0)
    coef = np.einsum("jh,w->jhw", model.b_h(), model.b_w())
    assert np.allclose(coef, np.einsum("jh,w->jhw", b_h, b_w), atol=1e-6)
    assert np.allclose(model.intercept, b, atol=1e-6)


def test_one_mask_and_a_batch_agree_and_a_saved_model_predicts_alike(tmp_path):
    masks, angles = bilinear_data(seed=6)
    model = vistr.TensorRegression.fit(masks, angles, terms=2)
    batch = model.predict(masks[:10])
    assert batch.shape == (10, 3)
    for k in range(10):
        assert np.array_equal(model.predict(masks[k]), batch[k])
    model.save(tmp_path / "tr.model")
    again = vistr.TensorRegression.load(tmp_path / "tr.model")
    assert np.array_equal(again.predict(masks[:10]), batch)
