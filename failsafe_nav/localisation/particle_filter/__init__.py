"""Rao-Blackwellized particle filter (FastSLAM 1.0 or 2.0) localiser, vectorised over envs x particles x landmarks."""

from failsafe_nav.localisation.particle_filter.filter import PROPOSALS, ParticleFilterLocaliser

__all__ = ["ParticleFilterLocaliser", "PROPOSALS"]
