"""Install ar601m_grasp the way ROS 2 expects an ament_python package.

The node executables are small launcher files under ``nodes/``, installed as data into
``lib/ar601m_grasp/`` (where ``ros2 run`` looks) so that the same layout results from
``pip install .`` into a venv and from ``colcon build``. The command-line tool
``ar601m-grasp`` is a console script.
"""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'ar601m_grasp'
HERE = Path(__file__).parent


def tree(folder: str) -> list[tuple[str, list[str]]]:
    """Data-file entries installing every file below ``folder`` into share/<pkg>/<folder>."""
    entries: dict[str, list[str]] = {}
    for path in sorted((HERE / folder).rglob('*')):
        if path.is_file() and '__pycache__' not in path.parts:
            relative = path.relative_to(HERE)
            entries.setdefault(f'share/{PACKAGE}/{relative.parent}', []).append(str(relative))
    return list(entries.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'lib/{PACKAGE}', sorted(str(p.relative_to(HERE)) for p in (HERE / 'nodes').glob('*'))),
        *tree('urdf'),
        *tree('config'),
        *tree('launch'),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ar601m_grasp developers',
    maintainer_email='dev@ar601m-grasp.invalid',
    description='Handle detection, grasp synthesis and arm planning for the AR-601M hand.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['ar601m-grasp = ar601m_grasp.cli:main']},
)
