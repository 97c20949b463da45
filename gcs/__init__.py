"""Ground control: CLI, MAVLink links, mission upload, flight, exports."""
