"""The infinite mixture of environment models: CRP prior, models, online EM.

:class:`EnvModelMixture` is the one LLIRL uses (Bayesian models on random features, an exact
online posterior); :class:`MLPEnvMixture` holds the paper's MLPs trained by EM. Both build on
:class:`MixtureBase` and satisfy the :class:`Mixture` protocol the LLIRL hooks need.
"""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.mixture.conjugate import EnvModelMixture
    from llirl.mixture.crp import CRPPrior
    from llirl.mixture.loss import MixtureMStepLoss
    from llirl.mixture.mixture import InferenceResult, Mixture, MixtureBase, ScoreResult
    from llirl.mixture.mlp import MLPEnvMixture, MLPEnvModel
    from llirl.mixture.regression import RandomFeatures
    from llirl.mixture.windows import MODEL_KINDS, build_windows, output_dim

_EXPORTS = {
    "CRPPrior": "llirl.mixture.crp",
    "EnvModelMixture": "llirl.mixture.conjugate",
    "InferenceResult": "llirl.mixture.mixture",
    "MLPEnvMixture": "llirl.mixture.mlp",
    "MLPEnvModel": "llirl.mixture.mlp",
    "MODEL_KINDS": "llirl.mixture.windows",
    "Mixture": "llirl.mixture.mixture",
    "MixtureBase": "llirl.mixture.mixture",
    "MixtureMStepLoss": "llirl.mixture.loss",
    "RandomFeatures": "llirl.mixture.regression",
    "ScoreResult": "llirl.mixture.mixture",
    "build_windows": "llirl.mixture.windows",
    "output_dim": "llirl.mixture.windows",
}
__all__ = [
    "MODEL_KINDS",
    "CRPPrior",
    "EnvModelMixture",
    "InferenceResult",
    "MLPEnvMixture",
    "MLPEnvModel",
    "Mixture",
    "MixtureBase",
    "MixtureMStepLoss",
    "RandomFeatures",
    "ScoreResult",
    "build_windows",
    "output_dim",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
