# colcon defaults for this workspace; the Makefile sets COLCON_DEFAULTS_FILE to this file and
# runs colcon from ros2_ws/, so build/ install/ log/ land here.
build:
  base-paths: ["../src", "../hardware", "../bringup"]
  symlink-install: true
  event-handlers: ["console_cohesion-", "summary+"]
