"""The Fast DDS profile of the realtime executables (``fastdds_profile.xml`` beside this file).

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process creates its first participant,
so the profile is named in the environment before ``rclpy.init``: by dz-run for the realtime
plant and controller it starts, and by the ``dz-plant`` / ``dz-controller`` executables
themselves. A profile the user names already is left alone (theirs wins), and another RMW
ignores the variable. Why the profile: see the comment in the XML file.
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ['PROFILE_ENV', 'PROFILE_PATH', 'use_profile']

#: The environment variable Fast DDS (2.x) reads its XML profiles from.
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'

#: dz_servo's profile (installed with the package).
PROFILE_PATH = Path(__file__).with_name('fastdds_profile.xml')


def use_profile(environ: MutableMapping[str, str] | None = None) -> str:
    """Name dz_servo's profile in ``environ`` (default ``os.environ``) unless one is named.

    Returns:
        The profile file in force afterwards.
    """
    env = os.environ if environ is None else environ
    if not env.get(PROFILE_ENV) and PROFILE_PATH.is_file():
        env[PROFILE_ENV] = str(PROFILE_PATH)
    return env.get(PROFILE_ENV, '')
