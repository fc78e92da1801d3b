"""The Bayesian layer: transition posteriors and checks, calibration, sampling of takes."""
from bayeshead.bayes.ppc import (
    PPCResult,
    codebook_label_sequences,
    decoded_label_sequences,
    posterior_predictive_check,
)
from bayeshead.bayes.sampler import Takes, sample_takes
from bayeshead.bayes.transitions import (
    TransitionPosterior,
    log_bayes_factor_by_row,
    shared_vs_separate_log_bayes_factor,
)

__all__ = [
    "PPCResult",
    "codebook_label_sequences",
    "decoded_label_sequences",
    "posterior_predictive_check",
    "Takes",
    "sample_takes",
    "TransitionPosterior",
    "log_bayes_factor_by_row",
    "shared_vs_separate_log_bayes_factor",
]
