"""The infinite mixture of environment models: CRP prior, models, online EM."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.mixture.conjugate import ConjugateEnvMixture, RandomFeatures
    from llirl.mixture.crp import CRPPrior
    from llirl.mixture.loss import MixtureMStepLoss
    from llirl.mixture.mixture import EnvModelMixture, InferenceResult, ScoreResult
    from llirl.mixture.models import MODEL_KINDS, EnvModel, build_windows, output_dim

_EXPORTS = {
    "CRPPrior": "llirl.mixture.crp",
    "ConjugateEnvMixture": "llirl.mixture.conjugate",
    "EnvModel": "llirl.mixture.models",
    "EnvModelMixture": "llirl.mixture.mixture",
    "InferenceResult": "llirl.mixture.mixture",
    "MODEL_KINDS": "llirl.mixture.models",
    "MixtureMStepLoss": "llirl.mixture.loss",
    "RandomFeatures": "llirl.mixture.conjugate",
    "ScoreResult": "llirl.mixture.mixture",
    "build_windows": "llirl.mixture.models",
    "output_dim": "llirl.mixture.models",
}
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
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
