"""Monitors over streamed data, the same live and offline: LCO detection, the flutter-margin
prediction, the flutter-test campaign, block pairing, and the live view."""
