"""CA: one policy, continuously adapted across all periods.

The baseline of the paper that LLIRL degenerates to with ``zeta = 0``: the policy that ended period
``t - 1`` starts period ``t``, with no memory of any earlier period. The lifelong loop already
trains one active policy, so CA adds nothing at the boundaries; the optimiser state carries over
too (plain SGD has none).
"""

from __future__ import annotations

from llirl.methods.base import LifelongMethod


class ContinualAdaptation(LifelongMethod):
    """Keeps adapting the same policy whenever the environment changes."""

    name = "ca"
