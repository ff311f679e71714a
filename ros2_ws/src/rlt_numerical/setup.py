from glob import glob

from setuptools import find_packages, setup

package_name = 'rlt_numerical'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/numerical_node.yaml']),
        ('share/' + package_name + '/ground_motions', ['ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2', 'ground_motions/README.md']),
        ('share/' + package_name + '/models', sorted(glob('models/*.py')) + ['models/README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Numerical substructure of the RTHT-RLT graph: SDOF frame, MDOF and OpenSees models, CR / alpha-OS / central difference integrators, ground motions.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'numerical_node = rlt_numerical.numerical_node:main',
        ],
    },
)
