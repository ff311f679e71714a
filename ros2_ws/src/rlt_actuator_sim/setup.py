from setuptools import find_packages, setup

package_name = 'rlt_actuator_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/actuator_node.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Actuator/damper node of the RTHT-RLT graph: one hardware interface: simulated servo-hydraulic actuator and viscous damper, or a UDP bridge to a real-time controller (and its emulator).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'actuator_node = rlt_actuator_sim.actuator_node:main',
            'controller_emulator = rlt_actuator_sim.emulator:main',
            'controller_test = rlt_actuator_sim.controller_test:main',
            'keygen = rlt_actuator_sim.linkauth:main',
        ],
    },
)
