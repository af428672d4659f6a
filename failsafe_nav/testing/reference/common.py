"""What both references share: the unicycle step, the range-bearing prediction and the gates."""

from __future__ import annotations

import math

import numpy as np

from failsafe_nav.localisation.uncertainty import CHI2_2DOF_99, CHI2_2DOF_9999

GATE = CHI2_2DOF_99  # a re-observation
NEW_GATE = CHI2_2DOF_9999  # EKF-SLAM opens a new landmark only beyond it from every mapped one


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _move(pose, v, w, dt):
    x, y, th = pose
    turn = w * dt
    chord = v * dt * (math.sin(turn / 2) / (turn / 2) if abs(turn) > 1e-12 else 1.0)
    return np.array([x + chord * math.cos(th + turn / 2), y + chord * math.sin(th + turn / 2), _wrap(th + turn)])


def _predict(pose, mean):
    dx, dy = mean[0] - pose[0], mean[1] - pose[1]
    q = max(dx * dx + dy * dy, 1e-6)
    r = math.sqrt(q)
    H = np.array([[dx / r, dy / r], [-dy / q, dx / q]])
    return np.array([r, _wrap(math.atan2(dy, dx) - pose[2])]), H


def _control_jacobian(pose, v, w, dt, step=1e-6):
    """d pose / d (v, w) by central differences: independent of the closed form under test."""
    columns = []
    for dv, dw in ((step, 0.0), (0.0, step)):
        ahead, behind = _move(pose, v + dv, w + dw, dt), _move(pose, v - dv, w - dw, dt)
        delta = ahead - behind
        delta[2] = _wrap(delta[2])
        columns.append(delta / (2 * step))
    return np.stack(columns, 1)
