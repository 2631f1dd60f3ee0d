"""Offline work on recordings: bag re-analysis, DAQ (CSV) import, campaigns over many bags,
and a bag served to the live view."""
