"""What goes in and out of files: trajectory CSV tables, figures, and rosbag2/MCAP bags
(read and written without rclpy).
"""
