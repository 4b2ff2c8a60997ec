"""The ROS 2 nodes: plant, filter, experiment and recorder.
"""
