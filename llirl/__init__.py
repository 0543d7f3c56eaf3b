"""llirl: lifelong incremental reinforcement learning on TorchRL."""

from llirl import schema as _schema  # noqa: F401  (registers the config schemas with Hydra)

__version__ = "0.1.0"
