"""Gearshift NVH (thesis §3.4-3.6): housing FRFs and impulse responses, MISO acceleration, shift events, clunk metrics."""
