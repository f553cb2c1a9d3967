"""ROS 2 over plain DDS (extra ``rgbd-mcl[ros2]``: cyclonedds, rosbags): the localizer node, the
recording player and the message types, following ROS 2's DDS conventions without a ROS installation."""
