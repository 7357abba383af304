"""Real-hardware drivers behind the HAL (``hal.driver.DRIVERS`` names them lazily)."""
