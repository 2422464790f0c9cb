"""The distributed runtime: Zenoh transport, service entry point, launcher, run configuration,
realtime scheduling and the MCAP log. Nothing here knows the control math."""
