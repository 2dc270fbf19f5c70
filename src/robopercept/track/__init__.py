"""Multi-object tracking and landmark tables."""

from robopercept.track.mot import MultiObjectTracker, TrackerConfig
from robopercept.track.scores import ScoreQuantiles

__all__ = ["MultiObjectTracker", "ScoreQuantiles", "TrackerConfig"]
