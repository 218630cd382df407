"""Sensor blocks of the block diagram: IMU, stereo landmark sensor."""
