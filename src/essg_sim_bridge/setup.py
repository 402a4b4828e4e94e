from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'essg_sim_bridge'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ESSG developers',
    maintainer_email='essg@example.org',
    description=('Embedded simulator on the iTHOR layouts (Open3D ray casting), the AI2-THOR adapter '
                 'and the sim_bridge node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_bridge = essg_sim_bridge.sim_bridge_node:main',
            'robot_stream = essg_sim_bridge.robot_stream_node:main',
        ],
    },
)
