"""The rig as plain objects: what the ROS nodes run, without ROS (the plant: amplifier,
perturbations, the streaming simulator and the sensors; the filter; the sweep controller).
"""
