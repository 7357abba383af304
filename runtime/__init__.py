"""The driver's runtime: its loop, lifecycle, limits, watchdog and modelled latency.

Above the HAL drivers and below the controller and the processes: no Zenoh here,
so the same loop runs in the driver process and in one process (`services.loopback`).
"""
