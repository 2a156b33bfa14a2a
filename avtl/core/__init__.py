"""Pure core: no file, socket, process or ROS access in this package."""
