"""Collectors: complete-episode batches for the lifelong protocol."""

from llirl.collectors.episodes import EpisodeCollector, episode_returns

__all__ = ["EpisodeCollector", "episode_returns"]
