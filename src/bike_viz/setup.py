from setuptools import find_packages, setup

package_name = "bike_viz"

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
    description="TF, odometry, robot description and markers of the bike for ROS tools",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "viz_node = bike_viz.viz_node:main",
        ],
    },
)
