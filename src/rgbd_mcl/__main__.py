import sys

from rgbd_mcl.cli import main

sys.exit(main())
