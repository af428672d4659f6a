"""Draws one of several generators per env and episode."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from failsafe_nav.arguments import ConfigError, resolve_class
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator


class MixedMap(MapGenerator):
    """Each row's map comes from one of ``components`` (name -> generator), drawn with
    probabilities proportional to ``weights`` (name -> weight; missing names weigh 1)."""

    def __init__(self, components: Mapping[str, MapGenerator], weights: Mapping[str, float] | None = None):
        if not components:
            raise ConfigError("map=mixed needs at least one component generator")
        self.names = list(components)
        self.components = [components[name] for name in self.names]
        weights = dict(weights or {})
        unknown = set(weights) - set(self.names)
        if unknown:
            raise ConfigError(f"map.weights names unknown components {sorted(unknown)}; known: {self.names}")
        try:
            self.weights = torch.tensor([float(weights.get(name, 1.0)) for name in self.names])
        except (TypeError, ValueError):
            raise ConfigError(f"map.weights={weights}: expected a number per component") from None
        if (self.weights < 0).any() or self.weights.sum() <= 0:
            raise ConfigError(
                f"map.weights must be >= 0 with a positive sum, got {dict(zip(self.names, self.weights.tolist()))}"
            )
        self.max_landmarks = max(c.max_landmarks for c in self.components)

    def generate(self, n, generator, device):
        probs = (self.weights / self.weights.sum()).to(device)
        choice = torch.multinomial(probs.expand(n, -1), 1, replacement=True, generator=generator)[:, 0]
        # Each component generates only its own rows: one call per component, none per env.
        rows = [(choice == k).nonzero().squeeze(-1) for k in range(len(self.components))]
        parts = [
            c.generate(len(r), generator, device).pad_to(self.max_landmarks) for c, r in zip(self.components, rows)
        ]
        return MapBatch.scatter(n, rows, parts)

    @classmethod
    def check_option(cls, node, cfg, key: str) -> None:
        """Each component's own rules."""
        components = node.get("components") or {}
        if not isinstance(components, Mapping):
            raise ConfigError(f"{key}.components={components!r}: expected the component maps by name")
        for name, component in components.items():
            if not isinstance(component, Mapping):
                raise ConfigError(
                    f"{key}.components.{name}={component!r}: a component is a map option's config (with _target_)"
                )
            if "_target_" in component:
                resolve_class(component._target_).check_option(component, cfg, f"{key}.components.{name}")
