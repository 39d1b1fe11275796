from setuptools import find_packages, setup

package_name = "bike_common"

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
    maintainer="Bike control team",
    maintainer_email="bike@example.com",
    description="Shared ROS helpers and the bike command",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bike = bike_common.cli:main",
            "dds_probe = bike_common.dds_probe:main",
        ],
    },
)
