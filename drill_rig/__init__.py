"""ROS 2 nodes over drill_sim (plant, filter, experiment, recorder) — arriving with the
node-suite issue."""
