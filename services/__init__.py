"""The multi-process service: driver node, controller node, supervisor and CLI over Zenoh.

Each process is `main(config)` plus a thin command-line entry. Key expressions
live in `services.keys`, wire schemas in `hal.messages`.
"""
