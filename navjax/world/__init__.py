"""World building: the MJCF scene (arena, obstacles, lidar) and per-world random layouts."""
