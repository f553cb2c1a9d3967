"""``python -m rgbd_mcl.ros2 [--map MAP] [--ros-args ...]``: the node, as ``rgbd-mcl ros2``."""

import sys

from rgbd_mcl.cli import main

sys.exit(main(["ros2", *sys.argv[1:]]))
