"""ament_python package wmm_control; executables go to lib/wmm_control (setup.cfg) so 'ros2 run wmm_control <exe>' works."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'wmm_control'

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
            'manipulator_controller = wmm_control.entry_points:manipulator_controller',
            'platform_controller = wmm_control.entry_points:platform_controller',
            'estop_reset = wmm_control.entry_points:estop_reset',
            'weld_supervisor = wmm_control.entry_points:weld_supervisor',
            'weld = wmm_control.entry_points:weld',
        ],
    },
)
