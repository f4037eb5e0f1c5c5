"""Sensors: the lidar ray caster."""
