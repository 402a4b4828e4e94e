from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'essg_perception'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/models', glob('models/*.pt') + glob('models/*.onnx') + glob('models/*.npz')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ESSG developers',
    maintainer_email='essg@example.org',
    description='Detectors, RGB-D back-projection and the local scene graph predictor; the perception node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rgbd_sync = essg_perception.rgbd_sync_node:main',
            'perception = essg_perception.perception_node:main',
        ],
    },
)
