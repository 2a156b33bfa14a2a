"""The streaming pipeline: one path for files, live streams, the server and ROS."""
