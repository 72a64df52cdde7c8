"""Adapters between outside formats (logs, rosbags, MAVLink) and the core types."""
