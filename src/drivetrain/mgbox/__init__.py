"""Magnetic gearbox driveline dynamics and controlled gearshift (thesis §5.3, ch. 7)."""
