"""Shipped field files (DESIGN §7): A, B, C and moving; load them with hardware.sim.field.load_field."""
