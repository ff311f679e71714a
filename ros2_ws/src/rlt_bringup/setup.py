from glob import glob

from setuptools import find_packages, setup

package_name = 'rlt_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/cases', sorted(glob('cases/*.yaml'))),
        ('share/' + package_name + '/launch', ['launch/rlt_graph.launch.py']),
        ('share/' + package_name + '/config', ['config/fastdds.xml', 'config/fastdds_nodes.xml',
                                                  'config/fastdds_hosts.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Bring-up of the RTHT-RLT graph: case files, launch file, offline and multi-process runners, the rlt command.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rlt = rlt_bringup.cli:main',
            'start_gate = rlt_bringup.gate:main',
        ],
    },
)
