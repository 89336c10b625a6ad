"""The suite's Fast DDS profile: which profiles file the nodes' participants read."""
from __future__ import annotations

import os

from arm_model import config_file


PROFILES_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def use_fastdds_profile(environ=os.environ) -> None:
    """Point Fast DDS at config/fastdds.xml (short writer heartbeats) unless the user gave a
    profiles file or another RMW is selected."""
    rmw = environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if rmw.startswith("rmw_fastrtps") and not any(environ.get(x) for x in PROFILES_VARIABLES):
        environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_file("fastdds.xml"))
