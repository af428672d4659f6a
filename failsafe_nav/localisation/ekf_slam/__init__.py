"""EKF-SLAM localiser: one Gaussian over (pose, landmark map) per env, batched over envs.

Per env the state is (x, y, heading, m_1x, m_1y, ..., m_Mx, m_My) with its full covariance. A
step predicts with the unicycle model, associates this scan with the known landmarks, corrects
with all of their observations at once (one joint update linearised at the prediction, in
Joseph form), then adds the landmarks seen for the first time with their cross-covariances
(Thrun, Burgard and Fox, *Probabilistic Robotics*, ch. 10; Sola, *Simultaneous localization and
mapping with the extended Kalman filter*, 2014). Map slots are allocated on first sight so the
used slots form a prefix; the heavy algebra runs on the prefix any env of the batch uses.

``jacobians="first_estimates"`` is the first-estimates Jacobian EKF (FEJ-EKF) of Huang, Mourikis
and Roumeliotis (*Analysis and improvement of the consistency of extended Kalman filter based
SLAM*, ICRA 2008; IJRR 29(5), 2010): the standard EKF linearises the motion at the corrected
pose and each observation at the landmark's current estimate, which gives the linearised system
an observable direction (global heading) that the true system lacks, so the filter gains spurious
information about its heading and grows overconfident on long runs. FEJ evaluates the motion
Jacobian between the predicted poses of consecutive steps and every observation Jacobian at the
landmark's first estimate, restoring the true system's unobservable subspace; the innovations
still use the current estimates. FEJ diverges where a first estimate was poor (large odometry
noise): the Jacobian then points from the robot to where the landmark was first thought to be.
``jacobians="observability_constrained"`` is the OC-EKF of the same authors (*Observability-based
rules for designing consistent EKF SLAM estimators*, IJRR 29(5), 2010): the same motion Jacobian,
and each observation Jacobian the one closest (Frobenius) to the standard one that annihilates
the unobservable subspace ``N`` (two translations and the rotation about the origin, with the
predicted pose and the landmark's first estimate): ``H* = H (I - N (N^T N)^-1 N^T)`` on the
pose and landmark columns.
"""

from failsafe_nav.localisation.ekf_slam.filter import JACOBIANS, EKFSLAMLocaliser

__all__ = ["EKFSLAMLocaliser", "JACOBIANS"]
