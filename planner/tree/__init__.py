"""The time-stamped tree the RRT variants share, and the variants as OMPL planners."""
