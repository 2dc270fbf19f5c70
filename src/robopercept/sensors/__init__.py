"""Sensors: the FMA force sensor's frames, force streams (serial, BLE, replay), force signals."""

from robopercept.sensors.fma import FmaReadings, FmaTransfer, decode_frames, encode_frames
from robopercept.sensors.force import (
    AbortMonitor,
    ContactEvent,
    Decision,
    ForceFilter,
    cusum_onset,
    detect_contacts,
    filter_force,
    time_over_threshold,
)

__all__ = [
    "AbortMonitor",
    "ContactEvent",
    "Decision",
    "FmaReadings",
    "FmaTransfer",
    "ForceFilter",
    "cusum_onset",
    "decode_frames",
    "detect_contacts",
    "encode_frames",
    "filter_force",
    "time_over_threshold",
]
