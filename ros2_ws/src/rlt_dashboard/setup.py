from pathlib import Path

from setuptools import find_packages, setup

package_name = 'rlt_dashboard'
web = [str(p) for p in Path('web').glob('*') if p.is_file()]
vendor = [str(p) for p in Path('web/vendor/uplot').glob('*') if p.is_file()]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/dashboard_node.yaml']),
        ('share/' + package_name + '/web', web),
        ('share/' + package_name + '/web/vendor/uplot', vendor),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Live dashboard of the RTHT-RLT graph in the browser (aiohttp, uPlot vendored), and of a recorded test.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'dashboard_node = rlt_dashboard.dashboard_node:main',
        ],
    },
)
