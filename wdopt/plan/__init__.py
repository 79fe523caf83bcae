"""Laser-rig planning: target ordering, gimbal allocation, whole-row static weeding."""
