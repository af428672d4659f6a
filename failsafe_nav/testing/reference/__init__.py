"""Plain references: a per-particle FastSLAM (1.0 and 2.0) and a per-env dense EKF-SLAM, in
loops and NumPy, one landmark at a time.

Only for checking :class:`ParticleFilterLocaliser` and :class:`EKFSLAMLocaliser` step by step
(tests) and measuring them (benchmark): given the same inputs (and random draws) they must agree
to 1e-4. Never used in training.
"""

from failsafe_nav.testing.reference.ekf_slam import ReferenceEKFSLAM
from failsafe_nav.testing.reference.fastslam import ReferenceFastSLAM, ReferenceParticle

__all__ = ["ReferenceEKFSLAM", "ReferenceFastSLAM", "ReferenceParticle"]
