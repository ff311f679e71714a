from setuptools import find_packages, setup

package_name = 'rlt_restart_module'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/restart_node.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Restart-loading node of the RTHT-RLT graph: cycle builder, repeatability judgment, 1 kHz setpoint stream.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'restart_node = rlt_restart_module.restart_node:main',
        ],
    },
)
