"""An explorer that covers the region where an environment's tasks can differ.

Uniform actions from a fixed start stay near the start: on navigation Type II a random walk from
(-0.5, -0.5) meets a puddle on 0.5-2.5% of its steps, so the tasks (puddle layouts) leave almost
no trace in the exploration data. The policy trained last goes where the reward is, but it changes
between periods, and data gathered by another behaviour looks like another environment. This
explorer does neither: it heads for random waypoints drawn uniformly in the task region, each row
with its own, a new one when the row is there or has tried for ``hold`` steps (a puddle in the
way), with uniform noise on every action. Its behaviour depends on its own random stream only, so
what differs between two periods' data is the task; and it sees the region about uniformly, so a
task that differs anywhere in it shows.

Measured on the mixture alone (3 puddle layouts recurring over 12 periods, one batch of 16
episodes a period, the default mixture with Gaussian noise): adjusted Rand index 1.0 on 12 seeds
of 12, against 0.0-0.35 with uniform actions (held for 1 to 100 steps) and 0.2-0.3 with the policy
trained last.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from llirl.policies.gaussian import UniformPolicy


class WaypointExplorer(UniformPolicy):
    """Heads for uniform random waypoints in a box of positions, with uniform action noise: a
    uniform policy (the same bounds, keys and generator) drawn towards a waypoint.

    The action of a row is ``clip(clip(waypoint - position) + u)``, ``u`` uniform in the action
    box times ``noise``, every clip to the action bounds: the position is read from the first
    ``len(region_low)`` observation entries and moved by the action (a velocity), as on the
    navigation tasks. Waypoints are drawn again when a row is within ``reach`` of its own or has
    held it for ``hold`` steps, and for every row when a rollout begins (:meth:`begin_rollout`,
    called by :class:`~llirl.collectors.EpisodeCollector`), so that a batch depends only on the
    generator's state when it starts.

    Args:
        low: the lower action bound (every coordinate).
        high: the upper action bound.
        region_low: the lower corner of the box the waypoints are drawn in.
        region_high: its upper corner.

    Keyword Args:
        reach: the distance at which a waypoint counts as reached. Defaults to ``0.05``.
        hold: the steps a waypoint is kept at most. Defaults to ``15``.
        noise: the action noise, as a fraction of the action range's half-width. Defaults to
            ``1.0``.
        generator: where the waypoints and the noise come from. Defaults to torch's global one.
    """

    def __init__(
        self,
        low: float,
        high: float,
        region_low: Sequence[float],
        region_high: Sequence[float],
        *,
        reach: float = 0.05,
        hold: int = 15,
        noise: float = 1.0,
        generator: torch.Generator | None = None,
        observation_key: str = "observation",
        action_key: str = "action",
        log_prob_key: str = "action_log_prob",
    ) -> None:
        if len(region_low) != len(region_high) or not region_low:
            raise ValueError("region_low and region_high need the same, non-zero length")
        if not all(b > a for a, b in zip(region_low, region_high, strict=True)):
            raise ValueError(f"need region_high > region_low, got {region_low}, {region_high}")
        if reach <= 0 or hold < 1 or noise < 0:
            raise ValueError(f"need reach > 0, hold >= 1, noise >= 0; got {reach}, {hold}, {noise}")
        super().__init__(low, high, len(region_low), generator=generator,
                         observation_key=observation_key, action_key=action_key,
                         log_prob_key=log_prob_key)  # fmt: skip
        self.region = (
            torch.tensor(region_low, dtype=torch.float32),
            torch.tensor(region_high, dtype=torch.float32),
        )
        self.reach, self.hold, self.noise = float(reach), int(hold), float(noise)
        self.waypoint: torch.Tensor | None = None
        self.held: torch.Tensor | None = None

    def _draw(self, rows: int, device: torch.device) -> torch.Tensor:
        low, high = (r.to(device) for r in self.region)
        u = torch.rand(rows, self.act_dim, generator=self.generator, device=device)
        return low + (high - low) * u

    def begin_rollout(self, rows: int, device: torch.device | str = "cpu") -> None:
        """New waypoints for ``rows`` rows: every rollout starts afresh."""
        self.waypoint = self._draw(rows, torch.device(device))
        self.held = torch.zeros(rows, dtype=torch.long, device=device)

    @torch.no_grad()
    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        position = observation[..., : self.act_dim]  # the action moves the position
        rows = position.shape[0]
        if self.waypoint is None or self.held is None or self.waypoint.shape[0] != rows:
            self.begin_rollout(rows, position.device)
        assert self.waypoint is not None and self.held is not None
        there = (self.waypoint - position).norm(dim=-1) < self.reach
        renew = there | (self.held >= self.hold)
        self.waypoint = torch.where(
            renew.unsqueeze(-1), self._draw(rows, position.device), self.waypoint
        )
        self.held = torch.where(renew, torch.zeros_like(self.held), self.held + 1)
        half = 0.5 * (self.high - self.low)
        u = torch.rand(position.shape, generator=self.generator, device=position.device)
        step = (self.waypoint - position).clamp(self.low, self.high)
        action = (step + self.noise * half * (2 * u - 1)).clamp(self.low, self.high)
        # not a density the learner uses: the behaviour is deterministic given its stream
        return action, torch.zeros(rows, device=position.device)


__all__ = ["WaypointExplorer"]
