"""python -m arm_bag info|recover BAG_DIR"""
import sys

from arm_bag.recover import main

sys.exit(main())
