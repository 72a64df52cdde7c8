"""Range-log formats: reading and writing the logs that replay and the simulator exchange (docs/log-format.md)."""
