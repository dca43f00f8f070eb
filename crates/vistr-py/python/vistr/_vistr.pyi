"""Type stubs of vistr's extension module (the Rust crates behind ``vistr``).

Conventions of every function here:

- Masks are ``bool`` or ``uint8`` arrays (non-zero is foreground): ``(H, W)`` for one,
  ``(T, H, W)`` for a run. Angles and residuals are radians, float64 (integer and float32
  arrays are converted). Array-likes (lists) are accepted.
- A wrong shape or dtype raises ``ValueError`` naming the argument and the expected
  shape. Arrays that are not C-contiguous are copied to C order (never read transposed).
- Errors from the Rust crates raise ``VistrError`` (a ``ValueError``) with their message;
  a missing file ``FileNotFoundError``, other I/O failures ``OSError``.
- Fits and pushes run with the GIL released.
"""

from collections.abc import Iterator, Sequence
from os import PathLike
from typing import Any, Literal, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str

StrPath = str | PathLike[str]
MaskArray = npt.NDArray[np.bool_] | npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike
Family = Literal["se", "m32", "m52"]

class VistrError(ValueError):
    """An error reported by vistr's Rust crates (a fit that failed, a damaged dataset,
    model or checkpoint, a setting out of range); the message is theirs."""

# ---------------------------------------------------------------------------------------
# Tensor regression (vistr-tr)

class TensorRegression:
    """The bilinear tensor regression ``â = Σ_r B_h^r X B_w^r + b`` from a binary mask
    ``X`` (H x W) to J joint angles, fitted by the paper's Algorithm 1 (streaming Tucker
    compression, then alternating least squares) without forming the training tensor.
    ``terms=1`` is the paper's model."""

    @staticmethod
    def fit(
        masks: MaskArray | ArrayLike,
        angles: ArrayLike,
        *,
        terms: int = 1,
        rank_h: float | int | Literal["full"] | None = None,
        rank_w: float | int | Literal["full"] | None = None,
        intercept: bool = True,
        ridge: float = 0.0,
        coefficient_ridge: float = 0.0,
        tol: float = 1e-6,
        max_iter: int = 10_000,
    ) -> TensorRegression:
        """Fits on masks ``(T, H, W)`` and their angles ``(T, J)`` (any unit; predictions
        come out in the same unit).

        ``rank_h``/``rank_w``: the mode ranks P and Q, as an energy share in (0, 1] to keep
        (default 0.95, the paper's), a number of components, or ``"full"``. ``terms``: R
        bilinear terms (vistr's detector uses 3 with ``coefficient_ridge=1e-3``).
        ``intercept=False`` is the paper's exact form ``B_h X B_w``. ``ridge``: a ridge on
        both ALS normal equations; ``coefficient_ridge``: the scale-free ridge on the
        coefficient tensor. ``tol``, ``max_iter``: ALS convergence.

        Raises ``ValueError`` for bad shapes, ``VistrError`` for a bad setting or a fit
        that fails (too few frames, all-empty masks, a singular system)."""
    def predict(self, masks: MaskArray | ArrayLike) -> FloatArray:
        """The estimated angles: ``(J,)`` for one mask ``(H, W)``, ``(T, J)`` for masks
        ``(T, H, W)`` (on all cores)."""
    def save(self, path: StrPath) -> None:
        """Saves the model (a vistr-tr model file)."""
    @staticmethod
    def load(path: StrPath) -> TensorRegression:
        """Loads a model written by ``save``."""
    @property
    def height(self) -> int:
        """Mask height H."""
    @property
    def width(self) -> int:
        """Mask width W."""
    @property
    def joints(self) -> int:
        """Number of joints J."""
    @property
    def terms(self) -> int:
        """Number of bilinear terms R."""
    @property
    def intercept(self) -> FloatArray:
        """The constant term b, ``(J,)``."""
    def b_h(self, r: int = 0) -> FloatArray:
        """Term r's ``B_h^r``, ``(J, H)`` (the term's scale is here)."""
    def b_w(self, r: int = 0) -> FloatArray:
        """Term r's ``B_w^r``, ``(W,)``, of unit norm."""
    @property
    def report(self) -> dict[str, Any]:
        """How the fit went: ``frames``, ``rank_h`` (P), ``rank_w`` (Q), ``terms``,
        ``kept_share_h``, ``kept_share_w``, ``iterations``, ``converged``, ``objective``
        (the ALS objective after each sweep, an array)."""

# ---------------------------------------------------------------------------------------
# Residual models and their one-step predictors (vistr-gp)

class Prediction(TypedDict):
    frame: int
    mean: FloatArray
    omega: float
    sigma: FloatArray

class FrameScore(TypedDict):
    frame: int
    mahalanobis: float
    half_log_det: float
    nll: float

class CycleScores(TypedDict):
    mahalanobis: FloatArray
    half_log_det: FloatArray
    nll: FloatArray

class Metrics:
    """The NLL and log-VOL of scored frames (the paper's Section 6 metrics)."""

    @property
    def nll(self) -> float:
        """Mean per-frame negative log-likelihood ``½ log|2π Σ̂_t| + ½ g_t``."""
    @property
    def log_vol(self) -> float:
        """Mean per-frame ``½ log|Σ̂_t|``."""
    @property
    def frames(self) -> int:
        """Frames averaged."""

class OneStepPredictor:
    """A stateful one-step-ahead predictor through one cycle at a time: the predictive
    ``N(m̂_t, Ω̂_t Σ)`` of the next residual given the cycle's earlier ones."""

    @property
    def joints(self) -> int:
        """Number of joints J."""
    @property
    def next_frame(self) -> int:
        """The frame the next ``step`` scores (0-based within the cycle)."""
    def reset(self) -> None:
        """Forgets the current cycle; the next frame is frame 0 of a new one."""
    def predict(self) -> Prediction:
        """The predictive distribution of the next frame: ``N(mean, omega * sigma)``.
        Raises ``VistrError`` past the predictor's horizon."""
    def step(self, residual: ArrayLike) -> FrameScore:
        """Scores ``residual`` ``(J,)`` as the next frame (``mahalanobis`` is ``g_t``,
        χ²_J under the model), then appends it to the history."""
    def skip(self) -> None:
        """Advances one frame without an observation (an occluded or lost frame)."""

class Mvgp:
    """The matrix-variate Gaussian process ``R ~ MN(M, K', Σ)`` on a grid of T frames
    with J outputs, ``K' = K_corr(ℓ) + σ² I`` (unit signal variance: Σ carries the
    amplitude)."""

    def __init__(
        self,
        mean: ArrayLike,
        sigma: ArrayLike,
        length_scale: float,
        noise_variance: float,
        *,
        family: Family = "se",
        step: float = 1.0,
    ) -> None:
        """An MVGP with known parameters: the prior mean ``(T, J)``, Σ ``(J, J)``
        (positive definite), the length scale ℓ (in units of ``step``) and the noise
        variance σ². ``family``: squared exponential, Matérn 3/2 or 5/2."""
    @staticmethod
    def fit(
        residuals: ArrayLike | Sequence[ArrayLike],
        *,
        family: Family = "se",
        step: float = 1.0,
        sigma_estimate: Literal["ml", "unbiased"] = "ml",
        initial: tuple[float, float] | None = None,
        max_iters: int = 100,
        method: Literal["auto", "dense", "levinson"] = "auto",
    ) -> Mvgp:
        """Fits by maximum likelihood to replications ``(N, T, J)`` (or a list of N
        ``(T, J)`` arrays), the mean being their per-frame average: L-BFGS on
        ``(log ℓ, log σ²)`` with Σ profiled out. ``sigma_estimate="ml"`` is the paper's
        ``S/(NT)``, ``"unbiased"`` ``S/((N-1)T)`` (same ℓ, σ²). ``initial``:
        ``(length_scale, noise_variance)`` to start from. ``method``: Levinson–Durbin with
        a dense fallback, or either alone."""
    @property
    def hyperparameters(self) -> dict[str, float]:
        """``{"length_scale": ℓ, "noise_variance": σ²}``."""
    @property
    def length_scale(self) -> float:
        """ℓ, in units of the grid step."""
    @property
    def noise_variance(self) -> float:
        """σ², relative to the unit signal variance."""
    @property
    def family(self) -> Family:
        """The kernel family."""
    @property
    def frames(self) -> int:
        """T, the frames of the grid."""
    @property
    def joints(self) -> int:
        """J."""
    @property
    def replications(self) -> int:
        """N, the replications fitted on (0 for known parameters)."""
    @property
    def mean(self) -> FloatArray:
        """The prior mean M, ``(T, J)``."""
    @property
    def sigma(self) -> FloatArray:
        """Σ, ``(J, J)``."""
    @property
    def report(self) -> dict[str, Any] | None:
        """How the fit went (``initial``, ``iterations``, ``evaluations``,
        ``termination``, ``jitter``, ``gradient`` in ``(log ℓ, log σ²)``, ``method``);
        ``None`` for known parameters."""
    def log_likelihood(self, residuals: ArrayLike | None = None) -> float | None:
        """Without arguments: the maximised log-likelihood of the fit (``None`` for known
        parameters). With replications ``(N, T, J)`` or one ``(T, J)``: their
        matrix-normal log-density under this model, summed."""
    def sample(self, n: int, seed: int = 0) -> FloatArray:
        """``n`` replications ``(n, T, J)`` drawn with a ChaCha8 generator seeded with
        ``seed`` (the same draws as vistr-gp's Rust tests for that seed)."""
    def one_step(
        self, *, window: int | None = None, mean_uncertainty: bool = True, extra_frames: int = 0
    ) -> OneStepPredictor:
        """A one-step predictor for a new cycle. ``window``: condition on the last
        ``window`` frames (``None``: every earlier frame, the paper's; 0: the prior
        predictive). ``mean_uncertainty``: scale Ω̂ by ``1 + 1/N`` for the estimated mean
        (``False`` is the paper's literal formula). ``extra_frames``: frames allowed past
        the grid."""
    def score_cycle(
        self,
        cycle: ArrayLike,
        *,
        window: int | None = None,
        mean_uncertainty: bool = True,
        extra_frames: int = 0,
    ) -> CycleScores:
        """Each frame's ``g_t``, ``½ log|Σ̂_t|`` and NLL term through ``cycle``
        ``(T, J)``, as arrays."""
    def metrics(
        self,
        cycles: ArrayLike,
        *,
        window: int | None = None,
        mean_uncertainty: bool = True,
        extra_frames: int = 0,
    ) -> Metrics:
        """The NLL and log-VOL over every frame of ``cycles`` (``(T, J)``, or
        ``(N, T, J)``: each cycle scored from its first frame)."""
    def nll(
        self, cycles: ArrayLike, *, window: int | None = None, mean_uncertainty: bool = True, extra_frames: int = 0
    ) -> float:
        """``metrics(cycles).nll``: the mean per-frame negative log-likelihood."""
    def log_vol(
        self, cycles: ArrayLike, *, window: int | None = None, mean_uncertainty: bool = True, extra_frames: int = 0
    ) -> float:
        """``metrics(cycles).log_vol``: the mean per-frame ``½ log|Σ̂_t|``."""

class IidGaussian:
    """One Gaussian ``N(m̂_1, Σ̂_1)`` for every frame: the paper's baseline."""

    @staticmethod
    def fit(residuals: ArrayLike | Sequence[ArrayLike]) -> IidGaussian:
        """Fits to replications ``(N, T, J)`` or a list of ``(T_i, J)`` arrays (lengths may
        differ; every frame is one sample)."""
    @property
    def mean(self) -> FloatArray:
        """m̂_1, ``(J,)``."""
    @property
    def sigma(self) -> FloatArray:
        """Σ̂_1, ``(J, J)`` (maximum likelihood)."""
    @property
    def samples(self) -> int:
        """Frames fitted on."""
    @property
    def joints(self) -> int:
        """J."""
    def one_step(self) -> OneStepPredictor:
        """A predictor: the same distribution at every frame."""
    def score_cycle(self, cycle: ArrayLike) -> CycleScores:
        """Each frame's ``g_t``, ``½ log|Σ̂_1|`` and NLL term through ``cycle``."""
    def metrics(self, cycles: ArrayLike) -> Metrics:
        """The NLL and log-VOL over every frame of ``cycles``."""
    def nll(self, cycles: ArrayLike) -> float:
        """The mean per-frame negative log-likelihood."""
    def log_vol(self, cycles: ArrayLike) -> float:
        """The mean per-frame ``½ log|Σ̂_1|``."""

class PhaseIndexed:
    """A Gaussian per phase (frame) of the cycle: a mean and a spread per phase, pooled
    over neighbouring phases, with one correlation between the joints; never conditioned
    on the cycle so far, so a persistent deviation stays visible."""

    @staticmethod
    def fit(
        residuals: ArrayLike | Sequence[ArrayLike],
        *,
        smoothing: int | None = None,
        floor_fraction: float | None = None,
        phase_sd: float | None = None,
    ) -> PhaseIndexed:
        """Fits to replications ``(N, T, J)`` or a list of ``(T_i, J)`` arrays (phase p is
        row p). ``smoothing`` (default 5): the variance at phase p is pooled over
        ``p - w ..= p + w``; ``floor_fraction`` (0.1): no spread below that share of the
        root-mean-square one; ``phase_sd`` (2): a live frame's phase uncertainty, frames."""
    @property
    def phases(self) -> int:
        """P, the phases reached by at least two replications."""
    @property
    def joints(self) -> int:
        """J."""
    @property
    def mean(self) -> FloatArray:
        """The mean per phase, ``(P, J)``."""
    @property
    def sd(self) -> FloatArray:
        """The predictive sd per phase, ``(P, J)``."""
    @property
    def correlation(self) -> FloatArray:
        """The correlation of the standardized residuals, ``(J, J)``."""
    @property
    def floor(self) -> float:
        """The sd floor applied."""
    @property
    def count(self) -> npt.NDArray[np.uint64]:
        """Replications per phase, ``(P,)``."""
    @property
    def replications(self) -> int:
        """Replications fitted on."""
    def one_step(self, *, extra_frames: int = 0) -> OneStepPredictor:
        """A predictor, scoring up to ``extra_frames`` past the last phase."""
    def score_cycle(self, cycle: ArrayLike, *, extra_frames: int = 0) -> CycleScores:
        """Each frame's ``g_t``, ``½ log|Σ̂_t|`` and NLL term through ``cycle``."""
    def metrics(self, cycles: ArrayLike, *, extra_frames: int = 0) -> Metrics:
        """The NLL and log-VOL over every frame of ``cycles``."""
    def nll(self, cycles: ArrayLike, *, extra_frames: int = 0) -> float:
        """The mean per-frame negative log-likelihood."""
    def log_vol(self, cycles: ArrayLike, *, extra_frames: int = 0) -> float:
        """The mean per-frame ``½ log|Σ̂_t|``."""

class ProfiledLikelihood(TypedDict):
    log_likelihood: float
    sigma: FloatArray
    gradient: FloatArray
    jitter: float
    method: Literal["dense", "levinson"]

def profiled_log_likelihood(
    residuals: ArrayLike | Sequence[ArrayLike],
    length_scale: float,
    noise_variance: float,
    *,
    family: Family = "se",
    step: float = 1.0,
    method: Literal["auto", "dense", "levinson"] = "auto",
) -> ProfiledLikelihood:
    """The MVGP's log-likelihood of replications ``(N, T, J)``, centred on their mean, at
    ``(ℓ, σ²)`` with Σ at its maximum ``Σ̂(θ) = S/(NT)``; its gradient in
    ``(log ℓ, log σ²)``; the jitter added and the path taken."""

def chi2_threshold(alpha: float, joints: int) -> float:
    """The per-frame alarm threshold: the ``1 - alpha`` quantile of ``χ²_J``."""

# ---------------------------------------------------------------------------------------
# The detector (vistr-detect)

class FitSettings(TypedDict, total=False):
    """The keywords of ``Detector.fit`` and ``Detector.fit_arrays``: ``vistr fit``'s flags."""

    paper: bool
    estimator: Literal["tr", "cnn"]
    terms: int
    residuals: Literal["mvgp", "iid", "phase"]
    per_frame: bool
    folds: int
    hold_out: int
    mewma: float
    cusum: float
    glr: int
    clean: str
    image: bool
    alpha: float
    threshold: Literal["bootstrap", "calibrated", "chi2"]
    confidence: float
    draws: int

class Detector:
    """A fitted detector: a vision state estimator, a model of the residuals
    ``reported - estimated`` and a threshold on a statistic of their standardized
    innovations. Immutable; any number of streams run on one detector. Pickles as its
    model file."""

    @staticmethod
    def load(path: StrPath) -> Detector:
        """Loads a model file written by ``vistr fit`` or ``Detector.save``."""
    def save(self, path: StrPath) -> None:
        """Saves the detector to a model file (written atomically)."""
    @staticmethod
    def fit(dataset: StrPath, *, cache: bool = True, **settings: Any) -> Detector:
        """Fits on a dataset folder's nominal fit runs, as ``vistr fit --data DIR`` does.

        The keywords are ``vistr fit``'s flags (``FitSettings``), combined as it combines
        them: without any, vistr's default detector (three-term tensor regression,
        phase-indexed residuals along the phase tracked from vision, CUSUM with k = 0.5,
        the bootstrap threshold at alpha = 0.005); ``paper=True`` the paper's ViSTR-GP
        (one term, MVGP residuals, each frame's g_t). ``residuals``: ``"mvgp"``, ``"iid"``
        or ``"phase"``; ``per_frame=True``, ``mewma=LAMBDA``, ``cusum=K`` or
        ``glr=WINDOW``: the tested statistic; ``folds=K`` or ``hold_out=N``: where the
        residual model's estimates come from; ``clean="median5,open,close"``: mask
        clean-up; ``image=True``: the image-space channel; ``alpha``; ``threshold``:
        ``"bootstrap"``, ``"calibrated"`` or ``"chi2"``; ``confidence`` and ``draws`` of
        the bootstrap; ``estimator="cnn"`` for the CNN baseline. ``cache=False`` neither
        reads nor writes the packed mask cache.

        Raises ``TypeError`` for an unknown keyword, ``ValueError`` for keywords that
        exclude each other, ``VistrError`` for a setting out of range or a failed fit, and
        warns (``UserWarning``) as the command line does about a frame-indexed residual
        model with an accumulated test."""
    @staticmethod
    def fit_arrays(
        masks_per_run: Sequence[MaskArray | ArrayLike],
        angles_per_run: Sequence[ArrayLike],
        *,
        joints: Sequence[str] | None = None,
        fps: float = 30.0,
        robot: str = "unknown",
        run_ids: Sequence[str] | None = None,
        **settings: Any,
    ) -> Detector:
        """Fits on nominal runs given as arrays, for data that never touched a disk: per
        run, masks ``(T_i, H, W)`` and reported angles ``(T_i, J)`` in radians. ``joints``
        names the joints (default ``j0``, ``j1``, ...); ``fps`` is the frame rate the
        stream's timestamps are checked against; ``run_ids`` name the runs in messages.
        The settings are ``Detector.fit``'s."""
    def to_bytes(self) -> bytes:
        """The detector as the bytes of its model file."""
    @staticmethod
    def from_bytes(data: bytes) -> Detector:
        """A detector from ``to_bytes``'s bytes."""
    def stream(self) -> Stream:
        """A new stream, at the first frame of a cycle."""
    @property
    def joints(self) -> list[str]:
        """Joint names, in the order of the reported angles."""
    @property
    def robot(self) -> str:
        """The robot, as the dataset names it."""
    @property
    def fps(self) -> float:
        """Frames per second."""
    @property
    def height(self) -> int:
        """Mask height H."""
    @property
    def width(self) -> int:
        """Mask width W."""
    @property
    def threshold(self) -> float:
        """The threshold in force: an alarm when the statistic exceeds it."""
    @property
    def threshold_rule(self) -> Literal["bootstrap", "calibrated", "chi2"]:
        """The rule that chose the threshold."""
    @property
    def alpha(self) -> float:
        """The target false-alarm rate per frame."""
    @property
    def estimator(self) -> Literal["tr", "cnn"]:
        """The state estimator."""
    @property
    def residuals(self) -> Literal["mvgp", "iid", "phase"]:
        """The residual model."""
    @property
    def accumulation(self) -> Literal["per_frame", "cusum", "mewma", "glr"]:
        """The tested statistic."""
    @property
    def sigma(self) -> FloatArray:
        """The residual covariance Σ (radians²), ``(J, J)``."""
    @property
    def fit_runs(self) -> list[str]:
        """The ids of the runs it was fitted on."""
    @property
    def fingerprint(self) -> str:
        """What identifies the model's content (checkpoints are bound to it)."""

class FrameReport:
    """The detector's verdict on one frame."""

    @property
    def frame(self) -> int:
        """The frame's index in the stream (lost frames count, so a gap shows)."""
    @property
    def cycle(self) -> int:
        """The cycle the frame was assigned to (0-based)."""
    @property
    def phase(self) -> int:
        """Where in the nominal cycle the frame is: the phase tracked from vision, or
        frames since the cycle's start for the frame-indexed models."""
    @property
    def statistic(self) -> float | None:
        """The tested statistic (``g_t``, or the accumulated one); ``None`` when the
        frame was not tested."""
    @property
    def threshold(self) -> float:
        """The threshold in force."""
    @property
    def alarm(self) -> bool:
        """Whether the frame raised an alarm (never on a degraded frame)."""
    @property
    def degraded(self) -> bool:
        """Whether the frame could not be tested."""
    @property
    def degraded_reason(self) -> str | None:
        """Why not, as a tag (``"empty_mask"``, ``"camera_moved"``, ``"non_finite_angle"``,
        ``"timestamp_gap"``, ...; the CSV's ``degraded_reason``), or ``None``."""
    @property
    def degraded_message(self) -> str | None:
        """Why not, in words, or ``None``."""
    @property
    def contributions(self) -> FloatArray | None:
        """Each joint's additive share of the statistic, ``(J,)`` (they sum to it)."""
    @property
    def top_joint(self) -> int | None:
        """The joint contributing most to the statistic."""
    @property
    def residual(self) -> FloatArray | None:
        """``reported - estimate`` (radians), ``(J,)``."""
    @property
    def estimate(self) -> FloatArray | None:
        """The vision estimate of the angles (radians), ``(J,)``."""
    @property
    def predictive_mean(self) -> FloatArray | None:
        """The residual's predictive mean (radians), ``(J,)``."""
    @property
    def predictive_sd(self) -> FloatArray | None:
        """The residual's predictive sd per joint (radians), ``(J,)``."""
    @property
    def omega(self) -> float | None:
        """Ω̂_t: the predictive covariance is ``Ω̂_t Σ``."""
    @property
    def image_statistic(self) -> float | None:
        """The image channel's statistic, when the detector has one and tested the frame."""
    @property
    def image_threshold(self) -> float | None:
        """The image channel's threshold, when the detector has one."""
    @property
    def camera_shift(self) -> tuple[int, int]:
        """The shift (columns, rows) the camera's image is registered at."""
    @property
    def vision_lost(self) -> bool:
        """Whether the camera has vouched for no frame for longer than the model's limit."""

class Reports(TypedDict):
    """``Stream.push_many``'s columns, one entry per frame (NaN, -1 or "" where a frame
    has no value)."""

    frame: npt.NDArray[np.int64]
    cycle: npt.NDArray[np.int64]
    phase: npt.NDArray[np.int64]
    statistic: FloatArray
    threshold: FloatArray
    alarm: npt.NDArray[np.bool_]
    degraded: npt.NDArray[np.bool_]
    degraded_reason: npt.NDArray[np.str_]
    top_joint: npt.NDArray[np.int64]
    camera_shift: npt.NDArray[np.int64]
    vision_lost: npt.NDArray[np.bool_]
    omega: FloatArray
    image_statistic: FloatArray
    image_threshold: FloatArray
    contributions: FloatArray
    residual: FloatArray
    estimate: FloatArray
    predictive_mean: FloatArray
    predictive_sd: FloatArray

class Stream:
    """A detector's online stream for one camera + controller pair (Rust's
    ``DetectorStream``): frames in order, each report at once, fixed memory. Pickles as its
    detector and checkpoint."""

    def push(self, mask: MaskArray | ArrayLike, angles: ArrayLike, t: float) -> FrameReport:
        """Tests one frame: the robot's mask ``(H, W)``, the reported angles ``(J,)``
        (radians, in the detector's joint order) and the frame's timestamp in seconds
        (increasing). What the stream decides itself (a NaN angle, an empty mask, a
        timestamp gap) is a degraded report, not an exception."""
    def push_many(self, masks: MaskArray | ArrayLike, angles: ArrayLike, times: ArrayLike) -> Reports:
        """Tests frames in order: masks ``(T, H, W)``, angles ``(T, J)``, times ``(T,)``;
        every report's values as arrays with one entry per frame (per-joint values
        ``(T, J)``, ``camera_shift`` ``(T, 2)``). The same reports as ``push`` frame by
        frame."""
    def checkpoint(self) -> bytes:
        """The stream's whole state, bound to its model: ``Stream.resume`` continues it
        exactly, in this process or another."""
    @staticmethod
    def resume(detector: Detector, data: bytes) -> Stream:
        """Continues a stream from ``checkpoint``'s bytes. Raises ``VistrError`` for
        damaged bytes or a checkpoint taken on another model."""
    def save_checkpoint(self, path: StrPath) -> None:
        """Writes the checkpoint to ``path`` (atomically)."""
    @staticmethod
    def load_checkpoint(detector: Detector, path: StrPath) -> Stream:
        """Resumes a stream from a checkpoint file."""
    @property
    def detector(self) -> Detector:
        """The detector this stream runs on."""
    @property
    def frames(self) -> int:
        """Frames seen so far, lost frames included."""
    @property
    def camera_shift(self) -> tuple[int, int]:
        """The shift (columns, rows) the camera's image is registered at."""

# ---------------------------------------------------------------------------------------
# Datasets (vistr-data)

class Run:
    """One run of a dataset: its masks, timestamps and angles as arrays."""

    @property
    def id(self) -> str:
        """The run id."""
    @property
    def kind(self) -> Literal["nominal", "attack"]:
        """Whether the run is attack-free."""
    @property
    def split(self) -> Literal["fit", "holdout"] | None:
        """A nominal run's split; ``None`` for an attack run."""
    @property
    def cycles(self) -> int:
        """Back-to-back cycles in the run."""
    @property
    def attack(self) -> dict[str, Any] | None:
        """An attack run's ``type``, ``severity_cm`` and ``onset_frame``."""
    @property
    def fault(self) -> dict[str, Any] | None:
        """A camera-side fault's ``kind``, ``onset_frame`` and ``end_frame``."""
    @property
    def times(self) -> FloatArray:
        """Timestamps (seconds), ``(T,)``."""
    @property
    def reported(self) -> FloatArray:
        """The controller's reported angles (radians), ``(T, J)``."""
    @property
    def truth(self) -> FloatArray | None:
        """The true angles (radians), ``(T, J)``, when recorded."""
    def masks(self) -> npt.NDArray[np.bool_]:
        """Every mask, ``(T, H, W)`` bool (decoded in parallel, through the mask cache)."""
    def mask(self, frame: int) -> npt.NDArray[np.bool_]:
        """Mask ``frame``, ``(H, W)`` bool."""
    def __len__(self) -> int: ...

class Dataset:
    """A dataset folder in vistr's interchange format (``docs/dataset-format.md``), read
    and checked when opened: every problem found is in the one ``VistrError``."""

    def __init__(self, path: StrPath, *, cache: bool = True) -> None:
        """Opens the dataset; ``cache=False`` neither reads nor writes the packed mask
        cache (for read-only folders)."""
    @property
    def root(self) -> PathLike[str]:
        """The folder."""
    @property
    def robot(self) -> str:
        """Robot model."""
    @property
    def joints(self) -> list[str]:
        """Joint names, in the column order of the angles."""
    @property
    def angle_unit(self) -> Literal["deg", "rad"]:
        """The unit on disk (arrays are always radians)."""
    @property
    def fps(self) -> float:
        """Frames per second."""
    @property
    def height(self) -> int:
        """Mask height H."""
    @property
    def width(self) -> int:
        """Mask width W."""
    @property
    def cycle_length(self) -> int:
        """Nominal frames per cycle."""
    @property
    def runs(self) -> list[Run]:
        """Every run, in manifest order."""
    @property
    def fit_runs(self) -> list[Run]:
        """The runs a fit uses: nominal, split "fit", without a camera fault."""
    def run(self, id: str) -> Run:
        """The run with this id (``KeyError`` if none)."""
    def __getitem__(self, key: str | int) -> Run:
        """A run by id or position."""
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Run]: ...
