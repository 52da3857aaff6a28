"""Coaxial planetary magnetic gears (thesis §5.1, ch. 6, §7.6): geometry, materials, mesh, 2D FEM."""
