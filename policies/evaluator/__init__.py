"""The evaluator and the paper's generation metrics (FID, Diversity, MModality, MMDist,
R-precision, IV, ADE/FDE, CUC), with baselines scored in the same run.

* :mod:`policies.evaluator.motions`: motions as the evaluator reads them;
* :mod:`policies.evaluator.model`, :mod:`policies.evaluator.trainer`: the contrastive
  text-motion evaluator (``haoi train evaluator``);
* :mod:`policies.evaluator.metrics`, :mod:`policies.evaluator.geometry`: the metrics;
* :mod:`policies.evaluator.baselines`, :mod:`policies.evaluator.rows`: the table's rows;
* :mod:`policies.evaluator.report`: ``haoi eval generation``.
"""

from policies.evaluator.config import EvaluatorConfig, EvaluatorTrainConfig
from policies.evaluator.errors import EvaluatorCheckpointError, EvaluatorError, EvaluatorInputError
from policies.evaluator.metrics import (
    diversity_cosine,
    diversity_euclidean,
    fid,
    mean_interval,
    mm_dist,
    multimodality,
    r_precision,
)
from policies.evaluator.motions import MotionSet, load_motions

__all__ = [
    "EvaluatorCheckpointError",
    "EvaluatorConfig",
    "EvaluatorError",
    "EvaluatorInputError",
    "EvaluatorTrainConfig",
    "MotionSet",
    "diversity_cosine",
    "diversity_euclidean",
    "fid",
    "load_motions",
    "mean_interval",
    "mm_dist",
    "multimodality",
    "r_precision",
]
