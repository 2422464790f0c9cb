"""Visualization: the robot and its safety state in Foxglove's well-known schemas."""
