from glob import glob

from setuptools import find_packages, setup

package_name = "herding_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["scenarios/*.yaml"]},  # the library, found beside catalog.py
    data_files=[
        # what colcon and ament look for; harmless under plain pip
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/scenarios", glob("herding_core/scenarios/*.yaml")),
    ],
    install_requires=["numpy", "PyYAML", "proxsuite"],
    python_requires=">=3.11",
    zip_safe=False,
    maintainer="Herding stack maintainers",
    maintainer_email="herding@example.org",
    description="ROS-free core of non-cooperative herding: dynamics, barrier rows, controllers, world and engine.",
    license="BSD-3-Clause",
)
