"""ament_python package definition for swimmer_sim.

Scripts go to ``lib/swimmer_sim`` (see setup.cfg) so that ``ros2 run swimmer_sim sim_node``
finds them; the ament index marker, package.xml and the parameter files go under
``share/swimmer_sim``.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "swimmer_sim"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE_NAME + "/config/fleets", glob("config/fleets/*.yaml")),
        ("share/" + PACKAGE_NAME + "/config/fastdds", glob("config/fastdds/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swimmer_sim developers",
    maintainer_email="swimmer-sim@example.org",
    description="Inchworm microswimmer simulation and frequency steering in non-Newtonian fluids",
    license="MIT",
    entry_points={
        "console_scripts": [
            "swimmer-sim = swimmer_sim.cli:main",
            "sim_node = swimmer_sim.nodes.sim_node:main",
            "steer_node = swimmer_sim.nodes.steer_node:main",
            "fleet_sim_node = swimmer_sim.nodes.fleet_sim_node:main",
            "fleet_steer_node = swimmer_sim.nodes.fleet_steer_node:main",
            "recorder = swimmer_sim.nodes.recorder:main",
        ],
    },
)
