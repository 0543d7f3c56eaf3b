"""The infinite mixture of environment models: CRP prior, models, online EM."""

from llirl.mixture.conjugate import ConjugateEnvMixture, RandomFeatures
from llirl.mixture.crp import CRPPrior
from llirl.mixture.loss import MixtureMStepLoss
from llirl.mixture.mixture import EnvModelMixture, InferenceResult, ScoreResult
from llirl.mixture.models import MODEL_KINDS, EnvModel, build_windows, output_dim

__all__ = [
    "MODEL_KINDS",
    "CRPPrior",
    "ConjugateEnvMixture",
    "EnvModel",
    "EnvModelMixture",
    "InferenceResult",
    "MixtureMStepLoss",
    "RandomFeatures",
    "ScoreResult",
    "build_windows",
    "output_dim",
]
