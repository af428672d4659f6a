"""Recording evaluation episodes for the Rerun viewer."""

from failsafe_nav.recording.blueprint import default_blueprint
from failsafe_nav.recording.rerun_recorder import RerunRecorder

__all__ = ["RerunRecorder", "default_blueprint"]
