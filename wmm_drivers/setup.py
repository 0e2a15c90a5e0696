"""ament_python package wmm_drivers; executables go to lib/wmm_drivers (setup.cfg) so 'ros2 run wmm_drivers <exe>' works."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'wmm_drivers'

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
        ('share/' + package_name + '/udev', glob('udev/*.rules')),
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
            'touch_sensor_driver = wmm_drivers.entry_points:touch_sensor_driver',
            'joint_sensor_driver = wmm_drivers.entry_points:joint_sensor_driver',
            'base_driver = wmm_drivers.entry_points:base_driver',
            'arm_driver = wmm_drivers.entry_points:arm_driver',
            'weld_driver = wmm_drivers.entry_points:weld_driver',
            'check = wmm_drivers.entry_points:check',
            'install_udev = wmm_drivers.entry_points:install_udev',
            'install_service = wmm_drivers.entry_points:install_service',
            'robot_service = wmm_drivers.entry_points:robot_service',
        ],
    },
)
