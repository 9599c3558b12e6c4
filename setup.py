"""ament_python package definition for dz_servo.

``pip install .`` puts only ``dz-*`` console scripts on ``PATH`` (generic names such as
``plant`` or ``record`` would shadow other tools). ``colcon build`` installs the same console
scripts to ``lib/dz_servo`` (see ``setup.cfg``) and, beside them, the short ROS names from
``scripts/ros2run/`` (``ros2 run dz_servo plant``), which stay off ``PATH`` on a pip install
(they land in ``<prefix>/lib/dz_servo``).
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'dz_servo'

# The node executables: ``dz-<name>`` on PATH, ``<name>`` for ``ros2 run`` (scripts/ros2run/,
# each calling the same ``main``).
_EXECUTABLES = {
    'plant': 'dz_plant.ros.plant_node:main',
    'controller': 'dz_control.ros.controller_node:main',
    'identify': 'dz_control.ros.identify_node:main',
    'record': 'dz_control.ros.record_node:main',
    'fault_injector': 'dz_control.ros.fault_injector:main',
}
_TOOLS = {
    'dz-run': 'dz_control.tools.run:main',
    'dz-analyze': 'dz_control.tools.analyze:main',
    'dz-bench': 'dz_control.tools.bench:main',
    'dz-live': 'dz_control.tools.live:main',
}
_console_scripts = [f'dz-{name} = {target}' for name, target in _EXECUTABLES.items()]
_console_scripts += [f'{name} = {target}' for name, target in _TOOLS.items()]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'lib/{PACKAGE}', [f'scripts/ros2run/{name}' for name in _EXECUTABLES]),
    ],
    package_data={'dz_plant': ['py.typed', 'ros/fastdds_profile.xml'], 'dz_control': ['py.typed']},
    install_requires=['setuptools', 'numpy', 'pyyaml'],
    zip_safe=True,
    maintainer='dz_servo developers',
    maintainer_email='dz-servo@example.org',
    description='Servo drive emulator with actuator dead-zone and dead-zone compensation.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': _console_scripts},
)
