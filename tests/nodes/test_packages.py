"""The workspace's packages: well-formed manifests, and every node executable installed."""


def test_every_package_manifest_is_well_formed_and_the_workspace_installs_every_executable():
    """A package.xml that is not XML (for example `--` inside a comment) makes colcon build the
    package as plain setuptools, without its ament index: `ros2 run` and the launcher then find
    none of its executables."""
    import xml.etree.ElementTree as ET

    from conftest import ROOT
    from herding_sim.launcher import find_executable

    for manifest in (ROOT / "herding_ws" / "src").glob("*/package.xml"):
        root = ET.parse(manifest).getroot()  # raises on malformed XML
        assert root.findtext("name") == manifest.parent.name
    for package, exe in (
        ("herding_control", "dog_node"),
        ("herding_control", "unicycle_bridge"),
        ("herding_control", "compose"),
        ("herding_sim", "sheep_sim"),
        ("herding_sim", "monitor"),
        ("herding_sim", "sheep_node"),
    ):
        assert find_executable(package, exe).is_file()


def test_every_module_of_every_package_imports():
    """A module moved, or a name moved out of a module, breaks its importers at their first start:
    every module imported here, so that it breaks here (a node process's import error is only its
    log's last line)."""
    import importlib
    import pkgutil

    for package in ("herding_core", "herding_ros", "herding_control", "herding_sim", "herding_research"):
        top = importlib.import_module(package)
        for info in pkgutil.walk_packages(top.__path__, f"{package}."):
            importlib.import_module(info.name)
