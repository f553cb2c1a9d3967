"""ROS 2 (extra ``rgbd-mcl[ros2]``): the localizer as an rclpy lifecycle node with nav2_amcl's interface,
the recording player, and the message types the pip wheels lack (``interfaces``). Conversion between
messages and the library's arrays lives in ``rgbd_mcl.rosmsg``."""
