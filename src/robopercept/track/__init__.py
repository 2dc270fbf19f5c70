"""Multi-object tracking and landmark tables."""

from robopercept.track.mot import MultiObjectTracker, TrackerConfig

__all__ = ["MultiObjectTracker", "TrackerConfig"]
