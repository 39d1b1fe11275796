from glob import glob

from setuptools import find_packages, setup

package_name = "bike_supervisor"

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
    maintainer="bike team",
    maintainer_email="bike@example.com",
    description="Safety supervisor of the riderless bicycle: modes, transitions and the "
    "command gate's limits",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "supervisor = bike_supervisor.supervisor_node:main",
        ],
    },
)
