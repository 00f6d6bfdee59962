"""ament_python package energy_planner: the numerical core and its ROS 2 nodes."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'energy_planner'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/config/robots', glob('config/robots/*')),
        ('share/' + PACKAGE + '/config/cells', glob('config/cells/*')),
        ('share/' + PACKAGE + '/config/problems', glob('config/problems/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='energy_planner maintainers',
    maintainer_email='energy-planner@example.com',
    description='Energy-optimal trajectories and task scheduling for robot cells.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'trajectory_service = energy_planner.nodes.trajectory_service:main',
            'cost_model = energy_planner.nodes.cost_model:main',
            'scheduler = energy_planner.nodes.scheduler:main',
            'energy-planner = energy_planner.cli:main',
        ],
    },
)
