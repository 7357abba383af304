"""``python -m grasp_hal``: the `grasp-hal` command."""

from grasp_hal.cli import main

raise SystemExit(main())
