import sys

from arm_motion.cli import main

sys.exit(main())
