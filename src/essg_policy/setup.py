from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'essg_policy'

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
    description=('The exploration policy (paper section 5): models, expert, imitation and reinforcement learning, '
                 'baselines, the policy node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'policy = essg_policy.policy_node:main',
        ],
    },
)
