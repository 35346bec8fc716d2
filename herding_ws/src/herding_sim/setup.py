from glob import glob

from setuptools import find_packages, setup

package_name = "herding_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Herding stack maintainers",
    maintainer_email="herding@example.org",
    description="Sim side of the herding stack: sheep simulator and behaviour, monitor, nominal player, launcher.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "sheep_sim = herding_sim.sheep_sim:main",
            "sheep_node = herding_sim.sheep_node:main",
            "monitor = herding_sim.monitor:main",
            "nominal_player = herding_sim.nominal_player:main",
            "herd = herding_sim.cli:main",
        ],
    },
)
