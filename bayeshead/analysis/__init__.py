"""Corpus analysis: the statistics of the paper's Table I (Busso et al. 2007, Sec. IV).

- :mod:`~bayeshead.analysis.statistics`: motion coefficient, range, velocity,
  sentence-level features, ANOVA and Tukey HSD across emotions;
- :mod:`~bayeshead.analysis.cca`: first canonical correlation, head motion vs prosody;
- :mod:`~bayeshead.analysis.discriminant`: Fisher LDA with leave-one-out;
- :mod:`~bayeshead.analysis.table`: :func:`table_one` and its JSON schema;
- :mod:`~bayeshead.analysis.plots`: :func:`plot_table_one` (matplotlib is imported on call).
"""
from bayeshead.analysis.cca import first_canonical_correlation, motion_at_prosody_rate, motion_prosody_cca
from bayeshead.analysis.discriminant import DiscriminantResult, lda_leave_one_out
from bayeshead.analysis.statistics import (
    SENTENCE_FEATURES,
    AnalysisWarning,
    GroupComparison,
    TukeyPair,
    VelocityStats,
    compare_emotions,
    mean_range,
    motion_coefficient,
    per_sentence_statistics,
    sentence_features,
    velocity_magnitude,
    velocity_stats,
)
from bayeshead.analysis.table import ANOVA_STATISTICS, SCHEMA, EmotionRow, TableOne, table_one
from bayeshead.analysis.plots import plot_table_one


__all__ = [
    "ANOVA_STATISTICS",
    "SCHEMA",
    "SENTENCE_FEATURES",
    "AnalysisWarning",
    "DiscriminantResult",
    "EmotionRow",
    "GroupComparison",
    "TableOne",
    "TukeyPair",
    "VelocityStats",
    "compare_emotions",
    "first_canonical_correlation",
    "lda_leave_one_out",
    "mean_range",
    "motion_at_prosody_rate",
    "motion_coefficient",
    "motion_prosody_cca",
    "per_sentence_statistics",
    "plot_table_one",
    "sentence_features",
    "table_one",
    "velocity_magnitude",
    "velocity_stats",
]
