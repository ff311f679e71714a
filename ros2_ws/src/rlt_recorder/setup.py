from setuptools import find_packages, setup

package_name = 'rlt_recorder'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/recorder_node.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Recorder node of the RTHT-RLT graph: every topic to a rosbag2 bag, with a loss account.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = rlt_recorder.recorder_node:main',
        ],
    },
)
