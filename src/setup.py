from glob import glob

from setuptools import find_packages, setup

package_name = 'store_rig'
share = 'share/' + package_name
# the rig and run files and the Foxglove layout (../config, outside this package's folder) keep their layout under
# share/store_rig/config, so a run file's relative reference to its rig file still resolves
config = [(share + '/config', sorted(glob('../config/*.yaml'))),
          (share + '/config/runs', sorted(glob('../config/runs/*.yaml'))),
          (share + '/config/foxglove', sorted(glob('../config/foxglove/*.json')))]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['tests', 'tests.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        (share, ['package.xml']),
        (share + '/launch', glob('launch/*.launch.py')),
        # the CLI goes to bin (on PATH), not lib/store_rig with the node executables
        ('bin', ['bin/store-rig']),
    ] + config,
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='store_rig maintainers',
    maintainer_email='store-rig@example.com',
    description='Nodes of the store_rig wind-tunnel aeroelastic rig emulator.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gust_generator = store_rig.nodes.gust_generator:main',
            'store_plant = store_rig.nodes.store_plant:main',
            'sensor_emulator = store_rig.nodes.sensor_emulator:main',
            'recorder = store_rig.nodes.recorder:main',
            'player = store_rig.nodes.player:main',
            'online_identifier = store_rig.nodes.online_identifier:main',
            'lco_detector = store_rig.nodes.lco_detector:main',
            'campaign = store_rig.nodes.campaign:main',
            'live_view = store_rig.nodes.live_view:main',
            'container = store_rig.nodes.container:main',
        ],
    },
)
