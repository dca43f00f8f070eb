"""vistr from Python: ViSTR-GP's models and detector on numpy arrays.

The Rust reference implementation of ViSTR-GP (online detection of data-integrity
attacks on robot arms, from camera masks), with the Rust crates' names:

- ``TensorRegression``: masks ``(T, H, W)`` to joint angles ``(T, J)`` (``vistr-tr``);
- ``Mvgp``, ``IidGaussian``, ``PhaseIndexed``: residual models of ``(N, T, J)`` cycles,
  their one-step predictors, NLL and log-VOL (``vistr-gp``);
- ``Detector`` and its ``Stream``: fitted on a dataset folder or on arrays, fed one frame
  (mask, reported angles, time) at a time or many, checkpointed and pickled
  (``vistr-detect``);
- ``Dataset``: a dataset in vistr's interchange format, its runs as arrays (``vistr-data``).

Arrays are checked at the boundary: a wrong shape or dtype is a ``ValueError`` naming the
expected shape; arrays that are not C-contiguous are copied, never read transposed. Errors
from the Rust crates are ``VistrError`` (a ``ValueError``) or ``OSError`` for files.
"""

from ._vistr import (
    Dataset,
    Detector,
    FrameReport,
    IidGaussian,
    Metrics,
    Mvgp,
    OneStepPredictor,
    PhaseIndexed,
    Run,
    Stream,
    TensorRegression,
    VistrError,
    __version__,
    chi2_threshold,
    profiled_log_likelihood,
)

#: The Rust name of ``Stream`` (``vistr_detect::DetectorStream``).
DetectorStream = Stream

__all__ = [
    "Dataset",
    "Detector",
    "DetectorStream",
    "FrameReport",
    "IidGaussian",
    "Metrics",
    "Mvgp",
    "OneStepPredictor",
    "PhaseIndexed",
    "Run",
    "Stream",
    "TensorRegression",
    "VistrError",
    "__version__",
    "chi2_threshold",
    "profiled_log_likelihood",
]
