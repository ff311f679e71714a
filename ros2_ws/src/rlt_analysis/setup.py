from setuptools import find_packages, setup

package_name = 'rlt_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RTHT-RLT maintainers',
    maintainer_email='maintainers@rtht-rlt.org',
    description='Post-test analysis of RTHT-RLT runs from their bags: metrics, figures, HTML report, the pure-numerical reference.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'report = rlt_analysis.report:main',
        ],
    },
)
