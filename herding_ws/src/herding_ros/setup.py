from setuptools import find_packages, setup

package_name = "herding_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Herding stack maintainers",
    maintainer_email="herding@example.org",
    description="The ROS wiring every node of the herding stack stands on: QoS, topics, parameters, CDR, the executor.",
    license="BSD-3-Clause",
)
