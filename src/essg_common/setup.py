from setuptools import find_packages, setup

PACKAGE = 'essg_common'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ESSG developers',
    maintainer_email='essg@example.org',
    description='Plumbing every ESSG package shares: typed parameters, QoS profiles, share paths, atomic writes.',
    license='Apache-2.0',
)
