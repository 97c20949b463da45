"""A lightweight multi-vehicle MAVLink simulator with an RSSI payload."""
