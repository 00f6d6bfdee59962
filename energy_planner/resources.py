"""Where the configuration files shipped with the package live.

Installed by colcon, they are in ``share/energy_planner/config`` of the install prefix;
run from a source checkout, in ``config/`` of the repository.
"""
from pathlib import Path

_SOURCE_CONFIG = Path(__file__).resolve().parent.parent / 'config'


def config_dir() -> Path:
    """The directory holding ``robots/`` and ``cells/``."""
    if _SOURCE_CONFIG.is_dir():
        return _SOURCE_CONFIG
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('energy_planner')) / 'config'


def robot_config(robot_id: str) -> Path:
    """The YAML of a shipped robot, e.g. ``robot_config('ur10')``."""
    return config_dir() / 'robots' / f'{robot_id}.yaml'
