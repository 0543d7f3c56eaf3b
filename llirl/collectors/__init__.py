"""Collectors: complete-episode batches for the lifelong protocol."""

from typing import TYPE_CHECKING

from llirl._lazy import lazy_exports

if TYPE_CHECKING:
    from llirl.collectors.episodes import EpisodeCollector, episode_returns

_EXPORTS = {
    "EpisodeCollector": "llirl.collectors.episodes",
    "episode_returns": "llirl.collectors.episodes",
}
__all__ = [
    "EpisodeCollector",
    "episode_returns",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
