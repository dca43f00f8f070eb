//! vistr's sequential tests against published average run lengths (ARL).
//!
//! Each check runs vistr's own [`Accumulator`](vistr_detect::accumulate::Accumulator)
//! (unclipped: the tables are for the textbook schemes) on i.i.d. innovations
//! `u_t ~ N(μ, Σ)` from a zero start, the shift present from the first frame,
//! and takes the run length as the 1-based index of the first frame whose
//! statistic exceeds the threshold. A check passes when the reference value is
//! within 3 Monte Carlo standard errors (sample sd of the run lengths / √n) of
//! the mean, plus a stated slack for the reference's own rounding or error.
//! The MEWMA tables are checked twice: against the published figures and
//! against the same ARLs from Rigdon's integral equations, which are accurate
//! to the third decimal where the published Markov-chain figures are not.
//! Every run is seeded, so a pass is reproducible; the run counts keep each
//! check to a few seconds at the workspace's opt-level 1.
//!
//! Conventions (vistr's, and the tables'): MEWMA `Z_t = λ u_t + (1 − λ) Z_{t−1}`,
//! `T²_t = (2 − λ)/λ · Z_tᵀ Σ⁻¹ Z_t` (the steady-state covariance
//! `λ/(2 − λ) Σ`); Crosier's MCUSUM `C_t = ‖S_{t−1} + u_t‖_Σ`, `S_t = 0` if
//! `C_t ≤ k`, else `(S_{t−1} + u_t)(1 − k/C_t)`, with vistr's statistic
//! `‖S_t‖²_Σ`, so Crosier's `‖S_t‖ > h` is vistr's statistic `> h²`. The ARL
//! depends on `μ` only through `δ = √(μᵀ Σ⁻¹ μ)` (both schemes are invariant
//! under `u → A u`), which `arl_depends_on_the_shift_only_through_its_mahalanobis_length`
//! checks. The last test checks what the Huber clip of vistr's default
//! accumulator does, as measured by `examples/arl_clip.rs`.
//! docs/measurements/2026-12-17-arl-tables.md has the measured tables.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared, Distribution, StandardNormal};
use vistr_detect::Accumulation;
use vistr_detect::accumulate::Clip;

/// The law of the standardized innovation `u_t` around its mean.
#[derive(Clone, Copy, Debug)]
enum Noise {
    Gaussian,
    /// Multivariate Student t with this many degrees of freedom, scaled to
    /// covariance `Σ` (a t_ν has covariance ν/(ν − 2)).
    StudentT(f64),
}

/// One Monte Carlo experiment.
struct Setup {
    rule: Accumulation,
    clip: Clip,
    /// `Σ`, `p x p` row-major.
    sigma: Vec<f64>,
    /// `μ`, the shift of the standardized innovation.
    mean: Vec<f64>,
    noise: Noise,
    /// Test the MEWMA against its exact covariance at frame t,
    /// `λ/(2 − λ) [1 − (1 − λ)^{2t}] Σ`, instead of the steady-state one: the
    /// statistic is vistr's divided by `1 − (1 − λ)^{2t}` (Lowry et al. 1992).
    time_varying: bool,
}

impl Setup {
    /// Textbook (unclipped) `rule` in `p` dimensions, Gaussian, `Σ = I`, no shift.
    fn new(rule: Accumulation, p: usize) -> Self {
        let sigma = (0..p * p).map(|i| if i / p == i % p { 1.0 } else { 0.0 }).collect();
        Self { rule, clip: Clip::Off, sigma, mean: vec![0.0; p], noise: Noise::Gaussian, time_varying: false }
    }

    /// A shift of Mahalanobis length `delta` along the first coordinate (`Σ = I`).
    fn shifted(mut self, delta: f64) -> Self {
        self.mean[0] = delta;
        self
    }

    /// `Σ` and `μ` replaced by [`correlated`] and a shift of length `delta`
    /// along `direction`.
    fn correlated(mut self, delta: f64, direction: &[f64]) -> Self {
        let p = self.mean.len();
        self.sigma = correlated(p);
        let length = quadratic(direction, &inverse(&self.sigma, p)).sqrt();
        self.mean = direction.iter().map(|d| delta * d / length).collect();
        self
    }
}

/// A Monte Carlo ARL: the mean run length and its standard error.
#[derive(Clone, Copy, Debug)]
struct Arl {
    mean: f64,
    se: f64,
}

/// No run may be longer than this (a guard against a threshold never met).
const MAX_RUN: usize = 1_000_000;

/// The ARL at each of `thresholds` from `runs` zero-state runs. The thresholds
/// share the runs (common random numbers): a run goes on until its statistic
/// exceeds the largest, and each threshold's run length is its first passage.
fn arl(setup: &Setup, thresholds: &[f64], runs: usize, seed: u64) -> Vec<Arl> {
    let p = setup.mean.len();
    let lower = cholesky(&setup.sigma, p);
    let sigma_inverse = inverse(&setup.sigma, p);
    let top = thresholds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lambda = match setup.rule {
        Accumulation::Mewma { lambda } => lambda,
        _ => {
            assert!(!setup.time_varying, "the time-varying covariance is the MEWMA's");
            0.0
        }
    };
    let chi2 = match setup.noise {
        Noise::StudentT(nu) => Some((nu, ChiSquared::new(nu).expect("degrees of freedom > 0"))),
        Noise::Gaussian => None,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut z, mut e, mut parts) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
    let (mut sum, mut sum_sq) = (vec![0.0; thresholds.len()], vec![0.0; thresholds.len()]);
    let mut first = vec![0usize; thresholds.len()];
    for _ in 0..runs {
        let mut acc = setup.rule.start_with(p, setup.clip);
        first.iter_mut().for_each(|f| *f = 0);
        // (1 − λ)^{2t}, for the time-varying covariance.
        let mut decay = 1.0;
        for t in 1..=MAX_RUN {
            z.iter_mut().for_each(|x| *x = StandardNormal.sample(&mut rng));
            // t_ν = z √(ν / w), w ~ χ²_ν; times √((ν − 2)/ν) for unit covariance.
            let scale = chi2.as_ref().map_or(1.0, |(nu, c)| ((nu - 2.0) / c.sample(&mut rng)).sqrt());
            for (r, x) in e.iter_mut().enumerate() {
                let noise: f64 = lower[r * p..r * p + r + 1].iter().zip(&z).map(|(l, z)| l * z).sum();
                *x = setup.mean[r] + scale * noise;
            }
            let mut statistic = acc.update(&e, &sigma_inverse, &mut parts);
            if setup.time_varying {
                decay *= (1.0 - lambda) * (1.0 - lambda);
                statistic /= 1.0 - decay;
            }
            for (f, h) in first.iter_mut().zip(thresholds) {
                if *f == 0 && statistic > *h {
                    *f = t;
                }
            }
            if statistic > top {
                break;
            }
        }
        for ((f, s), q) in first.iter().zip(&mut sum).zip(&mut sum_sq) {
            assert!(*f > 0, "a run of {MAX_RUN} frames without an alarm");
            *s += *f as f64;
            *q += (*f as f64).powi(2);
        }
    }
    let n = runs as f64;
    sum.iter()
        .zip(&sum_sq)
        .map(|(s, q)| {
            let mean = s / n;
            let variance = (q - n * mean * mean) / (n - 1.0);
            Arl { mean, se: (variance / n).sqrt() }
        })
        .collect()
}

/// Asserts `|measured − reference| ≤ 3 SE + slack` (`slack` for the
/// reference's own rounding or error).
fn assert_agrees(case: &str, measured: Arl, reference: f64, slack: f64) {
    let off = (measured.mean - reference).abs();
    println!("{case}: {reference}, measured {:.3} ± {:.3} (SE)", measured.mean, measured.se);
    assert!(
        off <= 3.0 * measured.se + slack,
        "{case}: measured ARL {:.3} ± {:.3} (SE) is {:.1} SE from {reference} (slack {slack})",
        measured.mean,
        measured.se,
        off / measured.se
    );
}

/// `Σ_ij = s_i s_j ρ^|i−j|` with spreads from 0.5 to 3 and `ρ = 0.6`: far
/// from the identity in both scale and correlation.
fn correlated(p: usize) -> Vec<f64> {
    let spread = |i: usize| [1.0, 2.0, 0.5, 3.0][i % 4];
    (0..p * p).map(|i| (i / p, i % p)).map(|(r, c)| spread(r) * spread(c) * 0.6f64.powi(r.abs_diff(c) as i32)).collect()
}

/// The lower Cholesky factor of `a` (`p x p`, row-major, positive definite).
fn cholesky(a: &[f64], p: usize) -> Vec<f64> {
    let mut l = vec![0.0; p * p];
    for r in 0..p {
        for c in 0..=r {
            let dot: f64 = (0..c).map(|k| l[r * p + k] * l[c * p + k]).sum();
            l[r * p + c] = if r == c { (a[r * p + r] - dot).sqrt() } else { (a[r * p + c] - dot) / l[c * p + c] };
        }
    }
    l
}

/// `a⁻¹` for `a` positive definite, by its Cholesky factor, row-major.
fn inverse(a: &[f64], p: usize) -> Vec<f64> {
    let l = cholesky(a, p);
    let mut out = vec![0.0; p * p];
    for col in 0..p {
        // L y = e_col, then Lᵀ x = y.
        let mut y = vec![0.0; p];
        for r in 0..p {
            let b = if r == col { 1.0 } else { 0.0 };
            y[r] = (b - (0..r).map(|k| l[r * p + k] * y[k]).sum::<f64>()) / l[r * p + r];
        }
        for r in (0..p).rev() {
            let x = (y[r] - (r + 1..p).map(|k| l[k * p + r] * out[k * p + col]).sum::<f64>()) / l[r * p + r];
            out[r * p + col] = x;
        }
    }
    out
}

/// `xᵀ A x` for `A` row-major.
fn quadratic(x: &[f64], a: &[f64]) -> f64 {
    let p = x.len();
    (0..p).map(|r| x[r] * (0..p).map(|c| a[r * p + c] * x[c]).sum::<f64>()).sum()
}

/// Runs per Monte Carlo ARL: 20,000 (for an ARL of 200, SE about 1.4, 0.7 %),
/// or `VISTR_ARL_RUNS` for a closer look (docs/measurements quotes 400,000,
/// `--release`, about three minutes on 2 cores).
fn runs() -> usize {
    std::env::var("VISTR_ARL_RUNS").map_or(20_000, |n| n.parse().expect("VISTR_ARL_RUNS: a number of runs"))
}

/// A row of a MEWMA table: `δ`, the published ARL, and the same ARL from the
/// integral equations of Rigdon (1995a, in control; 1995b, shifted), solved by
/// Nyström quadrature (Gauss–Legendre: 80 nodes in control, 40 a dimension
/// shifted, each unchanged in the third decimal with up to 160 / 60; the
/// script is fixtures/arl/integral_equations.py).
type Row = (f64, f64, f64);

/// Checks a MEWMA table two ways: against the integral equation's value
/// within 3 SE (the accurate figure), and against the published one within
/// 3 SE, its rounding and `allowance` (relative). The published figures are
/// Markov-chain approximations (Runger & Prabhu 1996), which the integral
/// equations show off by up to 0.4 % at p = 4 and 2.0 % at p = 20.
fn check_mewma_table(p: usize, h: f64, rows: &[Row], allowance: f64, seed: u64, setup: impl Fn(f64) -> Setup) {
    for (i, &(delta, published, integral)) in rows.iter().enumerate() {
        let measured = arl(&setup(delta), &[h], runs(), seed + i as u64)[0];
        let case = format!("MEWMA p {p}, lambda 0.1, h {h}, delta {delta}");
        assert_agrees(&format!("{case} (integral equation)"), measured, integral, 0.001);
        assert_agrees(&format!("{case} (published)"), measured, published, 0.005 + allowance * published);
    }
}

/// MEWMA, p = 4, λ = 0.1, h = 12.73 (ARL0 ≈ 200): Runger & Prabhu (1996),
/// J. Amer. Statist. Assoc. 91, 1701–1706, by their Markov chain; the same
/// figures in Molnau, Runger, Montgomery & Skinner (2001), J. Quality
/// Technology 33, 515–521. Σ is the correlated, unequal-scale [`correlated`]
/// matrix, the shift along a direction of no special meaning.
#[test]
fn mewma_p4_matches_runger_and_prabhu() {
    let rows = [
        (0.0, 199.78, 200.500),
        (0.5, 35.05, 35.072),
        (1.0, 12.17, 12.153),
        (1.5, 7.22, 7.203),
        (2.0, 5.19, 5.177),
        (3.0, 3.42, 3.408),
    ];
    let setup = |delta| Setup::new(Accumulation::Mewma { lambda: 0.1 }, 4).correlated(delta, &[1.0, -1.0, 2.0, 0.5]);
    check_mewma_table(4, 12.73, &rows, 0.005, 100, setup);
}

/// MEWMA, p = 20, λ = 0.1, h = 37.01 (ARL0 ≈ 200): Molnau et al. (2001), as
/// above; `Σ = I`. Their chain is coarser here: 61.62 at δ = 0.5 against the
/// integral equation's 62.893, hence the 2.5 % allowance.
#[test]
fn mewma_p20_matches_molnau_et_al() {
    let rows = [
        (0.0, 199.09, 201.195),
        (0.5, 61.62, 62.893),
        (1.0, 20.17, 20.105),
        (1.5, 11.40, 11.327),
        (2.0, 8.03, 7.999),
        (3.0, 5.18, 5.185),
    ];
    let setup = |delta| Setup::new(Accumulation::Mewma { lambda: 0.1 }, 20).shifted(delta);
    check_mewma_table(20, 37.01, &rows, 0.025, 200, setup);
}

/// MEWMA, p = 2, thresholds for an in-control ARL of 200 from Prabhu & Runger
/// (1997), J. Quality Technology 29, 8–15. The table rounds `h` to 0.01, so
/// the check is that 200 lies between the ARLs at `h ± 0.005`, each widened by
/// 3 SE (the runs are shared, so the two ends differ only by the threshold;
/// dARL/dh is about 80, so the rounding is worth ±0.4). The ARL at `h` itself
/// must match the integral equation (Rigdon 1995a) within 3 SE: 200.221,
/// 200.544, 200.218, whose exact thresholds for 200 are 7.347, 8.634, 9.648.
#[test]
fn mewma_p2_thresholds_match_prabhu_and_runger() {
    for (i, (lambda, h, integral)) in
        [(0.05, 7.35, 200.221), (0.1, 8.64, 200.544), (0.2, 9.65, 200.218)].into_iter().enumerate()
    {
        let setup = Setup::new(Accumulation::Mewma { lambda }, 2);
        let thresholds = [h - 0.01, h - 0.005, h, h + 0.005, h + 0.01];
        let a = arl(&setup, &thresholds, runs(), 300 + i as u64);
        let slope = (a[4].mean - a[0].mean) / 0.02;
        println!(
            "MEWMA p 2, lambda {lambda}, h {h}: ARL0 {:.2} ± {:.2} (SE); {:.2} at h − 0.005, {:.2} at h + 0.005; dARL/dh {slope:.0}",
            a[2].mean, a[2].se, a[1].mean, a[3].mean
        );
        let (low, high) = (a[1].mean - 3.0 * a[1].se, a[3].mean + 3.0 * a[3].se);
        assert!(low <= 200.0 && 200.0 <= high, "lambda {lambda}, h {h}: ARL0 in [{low:.1}, {high:.1}], not 200");
        assert_agrees(&format!("MEWMA p 2, lambda {lambda}, h {h} (integral equation)"), a[2], integral, 0.001);
    }
}

/// Crosier's MCUSUM, p = 2, k = 0.5, h = 5.5: Crosier (1988), Technometrics 30,
/// 291–303, gives it as the scheme with an in-control ARL of about 200. The
/// exact tabulated figure could not be checked here, so the tolerance is 5 %
/// of 200 besides 3 SE (the measured value is in docs/detector.md).
#[test]
fn mcusum_p2_in_control_arl_matches_crosier() {
    let setup = Setup::new(Accumulation::Cusum { k: 0.5 }, 2);
    // Crosier's ‖S_t‖ > h is vistr's ‖S_t‖² > h².
    let measured = arl(&setup, &[5.5f64.powi(2)], runs(), 400)[0];
    assert_agrees("MCUSUM p 2, k 0.5, h 5.5, delta 0 (Crosier, about)", measured, 200.0, 10.0);
}

/// vistr's MEWMA tests with the steady-state covariance, as the tables do.
/// With the exact covariance at frame t (Lowry et al. 1992) the statistic is
/// larger in the first ~2/λ frames, and the in-control ARL at the same
/// threshold is lower; the same runs feed both, so the difference is the
/// covariance alone.
#[test]
fn mewma_is_the_steady_state_form_the_tables_use() {
    let steady = Setup::new(Accumulation::Mewma { lambda: 0.1 }, 4);
    let exact = Setup { time_varying: true, ..Setup::new(Accumulation::Mewma { lambda: 0.1 }, 4) };
    let (a, b) = (arl(&steady, &[12.73], runs(), 500)[0], arl(&exact, &[12.73], runs(), 500)[0]);
    println!("time-varying covariance: ARL0 {:.2} ± {:.2} (SE)", b.mean, b.se);
    assert_agrees("MEWMA p 4, lambda 0.1, h 12.73, steady state (integral equation)", a, 200.500, 0.001);
    assert!(
        b.mean < a.mean - 3.0 * a.se.hypot(b.se),
        "time-varying covariance: ARL0 {:.2} ± {:.2}, not below the steady state's {:.2} ± {:.2}",
        b.mean,
        b.se,
        a.mean,
        a.se
    );
}

/// The ARL depends on the shift only through `δ`: a shift along the first
/// axis with `Σ = I` against one along another direction with the
/// correlated `Σ`. Independent runs, so the difference is
/// tested against the combined SE.
#[test]
fn arl_depends_on_the_shift_only_through_its_mahalanobis_length() {
    let cases = [
        (Accumulation::Mewma { lambda: 0.1 }, 4, 12.73, 0.5),
        (Accumulation::Mewma { lambda: 0.1 }, 4, 12.73, 1.0),
        (Accumulation::Cusum { k: 0.5 }, 2, 5.5f64.powi(2), 1.0),
    ];
    for (i, (rule, p, h, delta)) in cases.into_iter().enumerate() {
        let plain = Setup::new(rule, p).shifted(delta);
        let direction: Vec<f64> = (0..p).map(|j| [0.3, 1.0, -0.7, 2.0][j]).collect();
        let skewed = Setup::new(rule, p).correlated(delta, &direction);
        let seed = 600 + 2 * i as u64;
        let (a, b) = (arl(&plain, &[h], runs(), seed)[0], arl(&skewed, &[h], runs(), seed + 1)[0]);
        let se = a.se.hypot(b.se);
        println!("{rule:?}, delta {delta}: {:.3} ± {:.3} vs {:.3} ± {:.3}", a.mean, a.se, b.mean, b.se);
        assert!((a.mean - b.mean).abs() <= 3.0 * se, "{rule:?}, delta {delta}: {} vs {} (SE {se})", a.mean, b.mean);
    }
}

/// What vistr's Huber clip (innovations shortened to Mahalanobis length
/// `2√J` before they are accumulated) does to the in-control ARL, for `J = 6`
/// at the thresholds that give the unclipped schemes an ARL0 of 200 on
/// Gaussian innovations (`examples/arl_clip.rs`, which measured them:
/// 111.255 and 16.274). The same runs with and without the clip:
/// - Gaussian innovations exceed `2√J` on 5e-4 of frames (`χ²_6 > 24`), and
///   the clip moved ARL0 by +0.2 % (CUSUM) and +0.3 % (MEWMA) there; the
///   bound asserted is 2 %.
/// - Multivariate t5 innovations (unit covariance) are clipped far more
///   often; unclipped, their ARL0 at the same thresholds fell to 152 and 109,
///   clipped it was 267 and 203 (1.76 and 1.87 times); asserted: over 1.4.
#[test]
fn the_clip_leaves_a_gaussian_arl0_and_lengthens_a_heavy_tailed_one() {
    const RUNS: usize = 4_000;
    for (i, (rule, h)) in [(Accumulation::Cusum { k: 0.5 }, 111.255), (Accumulation::Mewma { lambda: 0.1 }, 16.274)]
        .into_iter()
        .enumerate()
    {
        let at = |clip, noise, seed| arl(&Setup { clip, noise, ..Setup::new(rule, 6) }, &[h], RUNS, seed)[0];
        let seed = 700 + 2 * i as u64;
        let (gaussian, gaussian_clipped) =
            (at(Clip::Off, Noise::Gaussian, seed), at(Clip::Huber, Noise::Gaussian, seed));
        let (t5, t5_clipped) =
            (at(Clip::Off, Noise::StudentT(5.0), seed + 1), at(Clip::Huber, Noise::StudentT(5.0), seed + 1));
        println!(
            "{rule:?}, h {h}: ARL0 Gaussian {:.1} / clipped {:.1}, t5 {:.1} / clipped {:.1}",
            gaussian.mean, gaussian_clipped.mean, t5.mean, t5_clipped.mean
        );
        let change = gaussian_clipped.mean / gaussian.mean - 1.0;
        assert!(change.abs() < 0.02, "{rule:?}: the clip moved a Gaussian ARL0 by {:.1} %", 100.0 * change);
        assert!(
            t5_clipped.mean > 1.4 * t5.mean,
            "{rule:?}: t5 ARL0 {:.1} clipped against {:.1}",
            t5_clipped.mean,
            t5.mean
        );
    }
}
