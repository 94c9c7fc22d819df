"""Logs: the file formats `anglestate localize` reads and writes, and converters from public
formats (UTIAS MRCLAM, ROS 2 bags). Above runtime/ (it builds on the localizer), below
verify/ and experiment/ (which write simulated logs in these formats)."""
