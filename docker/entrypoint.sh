#!/usr/bin/env bash
# Container entry point: ROS 2 Jazzy + the project's venv + the workspace overlay + DDS rules.
set -e
# shellcheck disable=SC1091
source /opt/bike/scripts/env.sh
exec "$@"
