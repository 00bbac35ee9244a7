"""The twin held against a rig: logs read and checked, replay, calibration and its report."""
