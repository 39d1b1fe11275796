"""Run colcon under the interpreter that runs this file: ``.venv/bin/python scripts/venv_colcon.py
build ...``.

colcon installs every ament_python console script (``install/<pkg>/lib/<pkg>/<exe>``, what
``ros2 run`` starts) with a shebang naming the interpreter colcon itself runs under. An apt
colcon runs under ``/usr/bin/python3``, which does not see the project's venv (osqp, filterpy,
mcap, ...), so ``ros2 run bike_mpc mpc_node`` would fail on ``import osqp``. The venv sees the
system site-packages where ROS comes from apt (``--system-site-packages``: rclpy and colcon
itself), so running colcon's own entry point under the venv's interpreter gives every entry
point an interpreter that imports all of it. ``make build`` and docker/Dockerfile build this
way; tests/test_entry_points.py checks each installed script's shebang interpreter.
"""

import sys

from colcon_core.command import main

if __name__ == "__main__":
    sys.argv[0] = "colcon"
    sys.exit(main())
