"""bayeshead.models: the synthesis model of paper Sec. V (docs/method/model.md).

Data flow: :class:`LBGQuantizer` (head-pose codebook) -> :mod:`segments`
(runs of constant cluster at 60 Hz) -> :class:`ClusterHMMSet` (prosody HMM per
emotion and cluster) and :class:`BigramModel` (cluster-sequence prior per
emotion).
"""
from bayeshead.models.bigram import BigramModel
from bayeshead.models.cluster_hmm import COVARIANCE_TYPES, FALLBACK_KINDS, ClusterHMMSet
from bayeshead.models.insertion import InsertionFit, fit_insertion
from bayeshead.models.pose_regression import PoseRegression
from bayeshead.models.segments import (
    Segments,
    cut_segments,
    group_label_sequences,
    group_segments,
    labels_to_prosody_rate,
    segment_labels,
)
from bayeshead.models.vq import LBGQuantizer

# The composite-HMM decoder (bayeshead.models.composite) is exported here once it lands.

__all__ = [
    "LBGQuantizer",
    "Segments",
    "labels_to_prosody_rate",
    "segment_labels",
    "cut_segments",
    "group_segments",
    "group_label_sequences",
    "ClusterHMMSet",
    "FALLBACK_KINDS",
    "COVARIANCE_TYPES",
    "BigramModel",
    "InsertionFit",
    "fit_insertion",
    "PoseRegression",
]
