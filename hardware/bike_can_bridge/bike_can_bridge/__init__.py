"""CAN bridge to the bike's motor driver and IMU: DBC codec, bridge core, lifecycle node and a
virtual bike ECU for tests (see hardware/README.md and docs/can.md)."""
