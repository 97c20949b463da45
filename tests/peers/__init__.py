"""Real MAVLink peers (MAVSDK, MAVProxy, pymavlink mavutil) against the simulator."""
