from setuptools import find_packages, setup

package_name = "herding_control"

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
    description="Dog side of non-cooperative herding: the dog node, the unicycle bridge, compose, their wire code.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "dog_node = herding_control.dog_node:main",
            "unicycle_bridge = herding_control.unicycle_bridge:main",
            "compose = herding_control.compose:main",
        ],
    },
)
