from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'essg_graph'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/models', glob('models/*.npz')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ESSG developers',
    maintainer_email='essg@example.org',
    description='The global scene graph: fusion of local graphs (paper section 4), metrics, and the global_graph node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'captioner = essg_graph.captioner_node:main',
            'global_graph = essg_graph.global_graph_node:main',
        ],
    },
)
