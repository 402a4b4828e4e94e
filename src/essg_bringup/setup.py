from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'essg_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    # `colcon test` runs pytest here: test/ links to the workspace's suite (the repository's test/)
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ESSG developers',
    maintainer_email='essg@example.org',
    description=('The essg command line, the process launcher, the MCAP recorder, replay and evaluation, '
                 'launch files and parameters.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'essg = essg_bringup.cli:main',
            'recorder = essg_bringup.recorder_node:main',
        ],
    },
)
