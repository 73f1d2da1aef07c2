"""ROS 2 nodes: thin adapters over :mod:`sommer_twin.cosim` (one executable each)."""
