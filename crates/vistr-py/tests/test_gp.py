"""The MVGP and the Gaussian baselines from Python against vistr-gp's golden fixtures
(crates/vistr-gp/fixtures/gp/make_golden.py: numpy/scipy, dense inverses, the Kronecker
form) with the Rust tests' tolerance (relative 1e-8, crates/vistr-gp/tests/golden.rs), and
the Rust recovery test's draws and checks (crates/vistr-gp/tests/recovery.rs)."""

import numpy as np
import pytest

import vistr


def close(got, want, what):
    tol = 1e-8 * max(abs(want), 1e-3)
    assert abs(got - want) <= tol, f"{what}: got {got!r}, want {want!r}"


def all_close(got, want, what):
    for a, b in zip(np.ravel(got), np.ravel(want)):
        close(float(a), float(b), what)


@pytest.mark.parametrize("family", ["se", "m32", "m52"])
@pytest.mark.parametrize("method", ["auto", "dense"])
def test_profiled_likelihood_sigma_and_gradient_match_numpy(gp_golden, family, method):
    g = gp_golden
    reps = np.array(g["replications"])
    got = vistr.profiled_log_likelihood(
        reps, g["hyper"]["length_scale"], g["hyper"]["noise_variance"], family=family, method=method
    )
    want = g["likelihood"][family]
    assert got["jitter"] <= 0.0
    assert got["method"] == ("levinson" if method == "auto" else "dense")
    close(got["log_likelihood"], want["log_likelihood"], family)
    all_close(got["sigma"], want["sigma"], "Sigma-hat")
    all_close(got["gradient"], want["gradient"], "gradient")


@pytest.mark.parametrize("family", ["se", "m52"])
@pytest.mark.parametrize("key,window", [("all", None), ("last5", 5), ("prior", 0)])
def test_one_step_predictive_matches_numpy(gp_golden, family, key, window):
    g = gp_golden
    model = vistr.Mvgp(
        np.array(g["model_mean"]),
        np.array(g["model_sigma"]),
        g["hyper"]["length_scale"],
        g["hyper"]["noise_variance"],
        family=family,
    )
    cycle = np.array(g["cycle"])
    p = model.one_step(window=window)
    want = g["one_step"][family][key]
    for t, w in enumerate(want):
        pred = p.predict()
        assert pred["frame"] == t
        all_close(pred["mean"], w["mean"], f"{family}/{key} frame {t}")
        close(pred["omega"], w["omega"], f"omega {t}")
        s = p.step(cycle[t])
        close(s["mahalanobis"], w["g"], f"g {t}")
        close(s["half_log_det"], w["half_log_det"], f"half_log_det {t}")
        close(s["nll"], w["nll"], f"nll {t}")
    # One frame past the grid is refused without extra frames.
    with pytest.raises(vistr.VistrError):
        p.step(np.zeros(3))
    # The whole cycle at once, and its metrics: the means of the frames' terms.
    scores = model.score_cycle(cycle, window=window)
    all_close(scores["mahalanobis"], [w["g"] for w in want], "score_cycle g")
    m = model.metrics(cycle, window=window)
    assert m.frames == len(want)
    close(m.nll, np.mean([w["nll"] for w in want]), "NLL")
    close(m.log_vol, np.mean([w["half_log_det"] for w in want]), "log-VOL")
    close(model.nll(cycle, window=window), m.nll, "nll()")
    close(model.log_vol(cycle, window=window), m.log_vol, "log_vol()")


def test_iid_baseline_matches_numpy(gp_golden):
    g = gp_golden
    iid = vistr.IidGaussian.fit(np.array(g["replications"]))
    all_close(iid.mean, g["iid"]["mean"], "m1")
    all_close(iid.sigma, g["iid"]["sigma"], "Sigma1")
    assert iid.samples == g["N"] * g["T"]
    p = iid.one_step()
    cycle = np.array(g["cycle"])
    for t in range(8):
        last = p.step(cycle[t])
    close(last["mahalanobis"], g["iid"]["g_frame7"], "iid g_7")
    close(vistr.chi2_threshold(0.005, 6), g["chi2_isf_0.005_6"], "chi2 quantile")


def numpy_profiled(reps, ell, s2):
    """The profiled log-likelihood the numpy way of make_golden.py (dense K', the
    Kronecker form of the matrix normal), squared exponential."""
    n, t, j = reps.shape
    d = reps - reps.mean(axis=0)
    tau = np.abs(np.arange(t)[:, None] - np.arange(t)[None, :])
    k = np.exp(-0.5 * (tau / ell) ** 2) + s2 * np.eye(t)
    kinv = np.linalg.inv(k)
    sigma = sum(di.T @ kinv @ di for di in d) / (n * t)
    cov = np.kron(sigma, k)
    sign, logdet = np.linalg.slogdet(cov)
    assert sign > 0
    cinv = np.linalg.inv(cov)
    ll = 0.0
    for di in d:
        x = di.T.reshape(-1)
        ll += -0.5 * (t * j * np.log(2 * np.pi) + logdet + x @ cinv @ x)
    return ll, sigma


def test_fit_on_the_golden_replications_maximises_the_numpy_likelihood(gp_golden):
    reps = np.array(gp_golden["replications"])
    model = vistr.Mvgp.fit(reps)
    h = model.hyperparameters
    ll, sigma = numpy_profiled(reps, h["length_scale"], h["noise_variance"])
    close(model.log_likelihood(), ll, "maximised log-likelihood")
    all_close(model.sigma, sigma, "Sigma-hat at the optimum")
    all_close(model.mean, reps.mean(axis=0), "the prior mean")
    # A stationary point of numpy's likelihood in (log l, log s2): central differences.
    e = 1e-4
    le, ls = np.log(h["length_scale"]), np.log(h["noise_variance"])
    f = lambda a, b: numpy_profiled(reps, np.exp(a), np.exp(b))[0]  # noqa: E731
    grad = [(f(le + e, ls) - f(le - e, ls)) / (2 * e), (f(le, ls + e) - f(le, ls - e)) / (2 * e)]
    assert max(abs(x) for x in grad) / reps.size < 1e-5, grad
    # And the maximum: both directions lose.
    for da, db in [(0.05, 0), (-0.05, 0), (0, 0.05), (0, -0.05)]:
        assert f(le + da, ls + db) < ll
    # The log-density of the replications under the fitted model is that likelihood.
    close(model.log_likelihood(reps), ll, "log_likelihood(residuals)")


def common_sigma(j):
    """crates/vistr-gp/tests/common/mod.rs: `sigma(j)`."""
    b = np.array([[1.0 if r == c else 0.3 * (((r * 5 + c * 3) % 7) / 7.0 - 0.4) for c in range(j)] for r in range(j)])
    s = b @ b.T
    s[np.diag_indices(j)] += 0.1 * (np.arange(j) + 1)
    return s


@pytest.mark.parametrize("n,t,j,seed", [(10, 200, 3, 5), (10, 634, 6, 6)])
def test_recovers_the_parameters_as_the_rust_recovery_test(n, t, j, seed):
    """crates/vistr-gp/tests/recovery.rs, on the same draws (ChaCha8 seeded alike)."""
    mean = np.sin(np.arange(t)[:, None] / 40.0 + np.arange(j)[None, :])
    truth = vistr.Mvgp(mean, common_sigma(j), 15.0, 0.05)
    reps = truth.sample(n, seed=seed)
    assert reps.shape == (n, t, j)
    ml = vistr.Mvgp.fit(reps)
    unbiased = vistr.Mvgp.fit(reps, sigma_estimate="unbiased")
    assert abs(ml.length_scale / 15.0 - 1) < 0.10, ml.report
    assert abs(ml.noise_variance / 0.05 - 1) < 0.20, ml.report
    assert unbiased.hyperparameters == ml.hyperparameters
    rel = lambda a, b: np.linalg.norm(a - b) / np.linalg.norm(b)  # noqa: E731
    assert rel(ml.sigma, common_sigma(j) * (n - 1) / n) < 0.15
    assert rel(unbiased.sigma, common_sigma(j)) < 0.15
    g = ml.report["gradient"]
    assert abs(g[0]) / (n * t * j) < 1e-5 and abs(g[1]) / (n * t * j) < 1e-5, ml.report


def test_the_phase_indexed_model_follows_the_cycle_shape():
    rng = np.random.default_rng(3)
    t, j = 80, 2
    shape = np.stack([2 * np.sin(2 * np.pi * np.arange(t) / t), np.zeros(t)], axis=1)
    reps = shape + 0.3 * rng.standard_normal((12, t, j))
    phased = vistr.PhaseIndexed.fit(reps)
    assert phased.phases == t and phased.joints == j and phased.replications == 12
    assert phased.mean.shape == (t, j) and phased.sd.shape == (t, j)
    assert np.allclose(phased.mean, reps.mean(axis=0), atol=1e-12)
    assert np.all(phased.count == 12)
    assert np.allclose(np.diag(phased.correlation), 1.0)
    # The i.i.d. model absorbs the cycle shape into its variance; the phase-indexed one
    # does not, so it scores a new cycle better.
    new = shape + 0.3 * rng.standard_normal((t, j))
    iid = vistr.IidGaussian.fit(list(reps))
    assert phased.nll(new) + 0.5 < iid.nll(new)
    assert phased.log_vol(new) < iid.log_vol(new)
