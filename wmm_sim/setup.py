"""ament_python package wmm_sim; executables go to lib/wmm_sim (setup.cfg) so 'ros2 run wmm_sim <exe>' works."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'wmm_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/doc', glob('doc/*.md')),
        ('share/' + package_name + '/foxglove', glob('foxglove/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='WMM developers',
    maintainer_email='dev@wmm-robotics.example.com',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim = wmm_sim.entry_points:sim',
            'composed_sim = wmm_sim.entry_points:composed_sim',
            'board_emulators = wmm_sim.entry_points:board_emulators',
            'run_sim = wmm_sim.entry_points:run_sim',
            'recorder = wmm_sim.entry_points:recorder',
            'player = wmm_sim.entry_points:player',
            'plot_bag = wmm_sim.entry_points:plot_bag',
            'replay_check = wmm_sim.entry_points:replay_check',
            'weld_report = wmm_sim.entry_points:weld_report',
            'foxglove_view = wmm_sim.entry_points:foxglove_view',
        ],
    },
)
