"""Draws one of several generators per env and episode."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from failsafe_nav.sim.maps.base import MapBatch, MapGenerator


class MixedMap(MapGenerator):
    """Each row's map comes from one of ``components`` (name -> generator), drawn with
    probabilities proportional to ``weights`` (name -> weight; missing names weigh 1)."""

    def __init__(self, components: Mapping[str, MapGenerator], weights: Mapping[str, float] | None = None):
        if not components:
            raise ValueError("map=mixed needs at least one component generator")
        self.names = list(components)
        self.components = [components[name] for name in self.names]
        weights = dict(weights or {})
        unknown = set(weights) - set(self.names)
        if unknown:
            raise ValueError(f"map.weights names unknown components {sorted(unknown)}; known: {self.names}")
        self.weights = torch.tensor([float(weights.get(name, 1.0)) for name in self.names])
        if (self.weights < 0).any() or self.weights.sum() <= 0:
            raise ValueError(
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
        from failsafe_nav.arguments import resolve_class

        for name, component in (node.get("components") or {}).items():
            if "_target_" in component:
                resolve_class(component._target_).check_option(component, cfg, f"{key}.components.{name}")
