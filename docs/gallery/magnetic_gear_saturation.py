"""Peak torques of the thesis' prototype magnetic gear (Table 6.5) three ways: the subdomain model
with ideal iron, the saturating subdomain model (poles and yokes on the 1010 B-H curve) and the
nonlinear FEM at the saturating model's peak angle. Prints a table; about 10 s.

    python docs/gallery/magnetic_gear_saturation.py
"""
from drivetrain.magnetics.analytic import peak_torques
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.fem import fem_torques

design = table_6_5()                                   # R_ext 62.5 mm, L 10 mm, 5/13/18 poles
ideal = peak_torques(design)                           # infinitely permeable iron
sat = peak_torques(design, saturation=Steel())        # 1010 steel
fem = fem_torques(design, 1, sat["theta_r_peak"], nonlinear=True, fit=True, order=2)

print(f"{'model':28s} {'T_sun (N m)':>12s} {'T_ring (N m)':>12s}")
for name, t in (("subdomain, ideal iron", ideal), ("subdomain, saturating", sat), ("nonlinear FEM (P2)", fem)):
    print(f"{name:28s} {t['sun']:12.3f} {t['ring']:12.3f}")
print(f"saturating model vs FEM: {sat['sun'] / fem['sun'] - 1:+.1%} sun, {sat['ring'] / fem['ring'] - 1:+.1%} ring "
      f"({sat['iterations']} Newton steps)")
