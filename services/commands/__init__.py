"""The service's commands of `grasp-hal`, one module a command group; `services.cli` adds them."""
