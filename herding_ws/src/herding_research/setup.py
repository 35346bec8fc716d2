from setuptools import find_packages, setup

package_name = "herding_research"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["prose/*.md"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Herding stack maintainers",
    maintainer_email="herding@example.org",
    description="Research tooling of the herding stack: sweeps, winnability and witnesses, results, benchmarks.",
    license="BSD-3-Clause",
    entry_points={
        # the `herd` commands this package adds (herding_sim.cli finds them by this group)
        "herding.commands": [
            "sweep = herding_research.commands:add_sweep",
            "winnable = herding_research.commands:add_winnable",
        ],
    },
)
