"""Ratios of a mechanical planetary set and of the coaxial magnetic gear (thesis ch. 4): the Willis
relation (Eq. 4.1) solved for the third speed, the six configurations of Table 4.1 for a 30/78
toothed set, and the magnetic gear's 5/13/18 equivalents.

    python docs/gallery/planetary_ratios.py
"""
from drivetrain import planetary as pl

tau = pl.basic_ratio(z_sun=30, z_ring=78)              # -Z_r/Z_s with the carrier held (Eq. 4.2)
print(f"basic ratio tau = {tau:.3f}")
speeds = pl.solve_speeds(tau, sun=3000.0, ring=0.0)    # ring held: the carrier's speed
print(f"sun 3000 rpm, ring held -> carrier {speeds['carrier']:.1f} rpm")
for c in pl.mechanical_configurations(30, 78):
    print(c)
print(f"magnetic gear 5/13/18: ratio {pl.magnetic_ratio(5, 13, 18):.3f}")
for c in pl.magnetic_configurations(5, 13, 18):
    print(c)
