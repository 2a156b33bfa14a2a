"""Causal temporal filtering of per-point decisions with the light-cycle structure (beyond the paper).

A pedestrian light stays in one state for seconds (walk 5-10 s and more, don't-walk longer), so a lone data
point that disagrees with its neighbours is almost always an error. :class:`LightCycleFilter` is a two-state
hidden Markov model (red, green) run as a forward filter: at each data point

    prior_j     = sum_i posterior_i * T[i, j]
    posterior_j ∝ prior_j * likelihood_j

with a sticky transition matrix ``T`` (switch probability ``p_switch`` per point, i.e. a mean dwell of
``point_s / p_switch`` seconds) and the per-point class probabilities (clipped to ``[floor, 1 - floor]`` so
an over-confident classifier cannot flip the state on its own) as likelihoods. It is causal, needs no future
points, and so runs live. The structure of the cycle enters twice:

- the dwell: ``p_switch`` is small because phases last many data points;
- the walk-onset alert (avtl.core.onset): a point in which the alert is heard raises the red->green switch
  probability to ``p_switch_on_alert``, so the filter follows a genuine change at once instead of after one or
  two points of lag.

A point whose method answered ``unavailable`` (no probabilities) only advances the prior. The output is the
posterior's arg-max and its probability; a posterior that is exactly 0.5 is unavailable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from avtl.core.types import LightState

_STATES = (LightState.RED, LightState.GREEN)


@dataclass(frozen=True)
class TemporalConfig:
    p_switch: float = 0.1
    p_switch_on_alert: float = 0.5
    floor: float = 0.1

    def to_dict(self) -> dict:
        return {"p_switch": self.p_switch, "p_switch_on_alert": self.p_switch_on_alert, "floor": self.floor}


class LightCycleFilter:
    """Two-state forward filter; call :meth:`update` once per data point, in order."""

    def __init__(self, config: TemporalConfig = TemporalConfig()):
        if not 0 < config.p_switch < 0.5:
            raise ValueError("p_switch must be in (0, 0.5)")
        if not 0 <= config.floor < 0.5:
            raise ValueError("floor must be in [0, 0.5)")
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.posterior = np.array([0.5, 0.5], np.float64)

    def _transition(self, alert: bool) -> np.ndarray:
        p = self.config.p_switch
        to_green = self.config.p_switch_on_alert if alert else p
        return np.array([[1.0 - to_green, to_green], [p, 1.0 - p]], np.float64)

    def update(self, probabilities: Sequence[float] | None, alert: bool = False) -> tuple[LightState, float]:
        """Fold in one point's (red, green) probabilities (``None``: no evidence); returns the new state."""
        prior = self.posterior @ self._transition(alert)
        if probabilities is None:
            post = prior
        else:
            lik = np.clip(np.asarray(probabilities, np.float64).reshape(2), 0.0, None)
            total = lik.sum()
            if total <= 0:
                post = prior
            else:
                lik = np.clip(lik / total, self.config.floor, 1.0 - self.config.floor)
                post = prior * lik
                post = post / post.sum()
        self.posterior = post
        if post[0] == post[1]:
            return LightState.UNAVAILABLE, 0.5
        k = int(np.argmax(post))
        return _STATES[k], float(post[k])


def filter_sequence(
    probabilities: Sequence[Sequence[float] | None],
    alerts: Sequence[bool] | None = None,
    config: TemporalConfig = TemporalConfig(),
) -> list[tuple[LightState, float]]:
    """Run :class:`LightCycleFilter` over a whole sequence (offline convenience; same result as live)."""
    f = LightCycleFilter(config)
    alerts = alerts if alerts is not None else [False] * len(probabilities)
    return [f.update(p, a) for p, a in zip(probabilities, alerts, strict=True)]
