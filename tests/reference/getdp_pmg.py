#!/usr/bin/env python3
"""An independent reference for the torques of a coaxial magnetic gear: the same 2D problem meshed by
gmsh (unstructured, the whole gear remeshed at the given angles) and solved by GetDP (Debian package
``getdp``), so that the tests and bench/bench_pmg.py compare drivetrain's FEM with it live wherever
GetDP is installed. It shares nothing with drivetrain's mesh or solver (only the conventions below).

Geometry (lengths in mm in DESIGN.json, SI inside): the radial stack from the bore, sun yoke, sun
magnets, inner gap, steel poles (half their pitch, pole 0 centred on the x axis), outer gap, ring
magnets, ring yoke; air in the bore and to 1.2 R_ext outside, A = 0 there. Magnets radial, alternating,
the first sun (ring) magnet north-out from theta_s (theta_r), mu_r 1.05. Steel linear (mu_r) or the
FEMM 1010 B-H curve as nu(b^2) interpolated linearly (Newton, GetDP's JacNL). Torques: the Maxwell
stress averaged over each air-gap annulus (Arkkio), T = L 2 pi / (pi (r_o^2 - r_i^2)) int r^2 B_r B_t / mu0.

    python tests/reference/getdp_pmg.py DESIGN.json [--theta-s DEG] [--theta-r DEG] [--nonlinear]
        [--mu-steel 4000] [--h-gap MM] [--h MM]

DESIGN.json keys: R_ext, yoke_s, pm_s, gap, poles, pm_r, yoke_r, L (mm), ns, nr, q, Br (T).
Prints one JSON line: T_sun_Nm (torque on the sun), T_ring_Nm (torque on the ring), elements,
getdp_seconds (the GetDP run alone), total_seconds (mesh + GetDP + reading).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

B_1010 = [0, 0.2402, 0.8654, 1.1106, 1.2458, 1.331, 1.3895, 1.4446, 1.5187, 1.5851, 1.6671, 1.7061, 1.7842,
          1.8631, 1.9008, 1.9493, 2.0125, 2.1012, 2.1439, 2.1869]
H_1010 = [0, 238.73, 795.77, 1591.5, 3183.1, 4774.6, 6366.2, 7957.7, 11937, 15915, 23873, 31831, 55704,
          79577, 103450, 127320, 159150, 206900, 254650, 318310]
REGIONS = {"air": 1, "gap_inner": 2, "gap_outer": 3, "steel": 4, "pm_sun_out": 5, "pm_sun_in": 6,
           "pm_ring_out": 7, "pm_ring_in": 8}
BOUNDARY = 100

# this script on the four Table 6.1 standard designs (variants of examples/pmg_table61.toml,
# L = 100 mm), nonlinear 1010 steel, theta_s = 0, theta_r = 90/13 deg, run on 2026-12-14 (T_sun, T_ring
# on the ring): what the tests compare with where GetDP is not installed
RECORDED_TABLE_6_1 = {"a05": (32.07041589820196, 83.43176819754109),
                      "a05_thick": (33.35679879368231, 86.83286297085532),
                      "a09": (42.45652413811678, 110.6003004392961),
                      "a09_thick": (37.87474017732358, 98.74102786496044)}


# the Table 6.5 prototype in this script's DESIGN.json form (mm)
TABLE_6_5_MM = {"R_ext": 62.5, "yoke_s": 13, "pm_s": 6.75, "gap": 1.5, "poles": 4.25, "pm_r": 5, "yoke_r": 11,
                "L": 10, "ns": 5, "nr": 13, "q": 18, "Br": 1.28}
LENGTHS = ("R_ext", "yoke_s", "pm_s", "gap", "poles", "pm_r", "yoke_r", "L")


def available() -> bool:
    return shutil.which("getdp") is not None


def to_si(design_mm: dict) -> dict:
    """DESIGN.json (lengths in mm) with its lengths in m."""
    return {k: (v * 1e-3 if k in LENGTHS else v) for k, v in design_mm.items()}


def magnet_sign(a: float, th: float, n: int) -> str:
    """'out' or 'in': the magnetisation of the magnet at angle a of a ring of n pole pairs whose first
    north-out magnet starts at th."""
    return "out" if int(math.floor(((a - th) % (2 * math.pi)) / (math.pi / n))) % 2 == 0 else "in"


def radii(d: dict) -> list[float]:
    """Bore radius, then the outer radius of each of the seven layers (m)."""
    stack = [d["yoke_s"], d["pm_s"], d["gap"], d["poles"], d["gap"], d["pm_r"], d["yoke_r"]]
    R = [d["R_ext"] - sum(stack)]
    for t in stack:
        R.append(R[-1] + t)
    return R


def mesh(d: dict, th_s: float, th_r: float, path: Path, h_gap: float, h: float) -> int:
    """Mesh the gear at rotor angles th_s, th_r (rad, carrier at 0) into a gmsh 2.2 file; returns the
    number of triangles."""
    import gmsh

    R = radii(d)
    R_out = 1.2 * R[7]
    ns, nr, q = d["ns"], d["nr"], d["q"]
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Verbosity", 0)
        gmsh.model.add("pmg")
        occ = gmsh.model.occ
        disks = [occ.addDisk(0, 0, 0, r, r) for r in R + [R_out]]

        def ray(a, r1, r2):
            return occ.addLine(occ.addPoint(r1 * math.cos(a), r1 * math.sin(a), 0),
                               occ.addPoint(r2 * math.cos(a), r2 * math.sin(a), 0))

        lines = [ray(th_s + k * math.pi / ns, R[1], R[2]) for k in range(2 * ns)]
        lines += [ray(th_r + k * math.pi / nr, R[5], R[6]) for k in range(2 * nr)]
        pitch = 2 * math.pi / q
        lines += [ray(k * pitch + s * pitch / 4, R[3], R[4]) for k in range(q) for s in (-1, 1)]
        occ.fragment([(2, t) for t in disks], [(1, t) for t in lines])
        occ.synchronize()
        groups: dict[str, list[int]] = {k: [] for k in REGIONS}
        for _, tag in gmsh.model.getEntities(2):
            # a point inside the surface: its centre of mass, or for an annulus a point on its mid-circle
            x, y, _ = occ.getCenterOfMass(2, tag)
            r = math.hypot(x, y)
            if r < 1e-9 * R[7]:
                area = occ.getMass(2, tag)
                inner = min((abs(math.pi * (b * b - a * a) - area), (a + b) / 2)
                            for a, b in zip([0.0] + R, R + [R_out]))[1]
                r, a = inner, 0.0
            else:
                a = math.atan2(y, x)
            groups[_region(R, r, a, th_s, th_r, ns, nr, q)].append(tag)
        for name, tags in groups.items():
            if tags:
                gmsh.model.addPhysicalGroup(2, tags, REGIONS[name])
        outer = [t for _, t in gmsh.model.getEntities(1)
                 if abs(occ.getMass(1, t) - 2 * math.pi * R_out) < 1e-6 * R_out]
        gmsh.model.addPhysicalGroup(1, outer, BOUNDARY)
        f = gmsh.model.mesh.field
        fid = f.add("MathEval")
        # h_gap in the middle of the gap region, growing linearly to h_gap + h one gap-region width away
        mid, width = 0.5 * (R[2] + R[5]), R[5] - R[2]
        f.setString(fid, "F", f"{h_gap} + {h}*Min(1, Abs(Sqrt(x*x+y*y)-{mid})/{width})")
        f.setAsBackgroundMesh(fid)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.write(str(path))
        return len(gmsh.model.mesh.getElementsByType(2)[0])
    finally:
        gmsh.finalize()


def _region(R, r, a, th_s, th_r, ns, nr, q) -> str:
    pitch = 2 * math.pi / q
    if r < R[0] or r > R[7]:
        return "air"
    if r < R[1] or r > R[6]:
        return "steel"
    if r < R[2]:
        return f"pm_sun_{magnet_sign(a, th_s, ns)}"
    if r < R[3]:
        return "gap_inner"
    if r < R[4]:
        return "steel" if (a + pitch / 4) % pitch < pitch / 2 else "air"
    if r < R[5]:
        return "gap_outer"
    return f"pm_ring_{magnet_sign(a, th_r, nr)}"


def problem(d: dict, R: list[float], nonlinear: bool, mu_steel: float) -> str:
    """The GetDP problem (.pro): A_z in Form1P, magnets as nu Br sources, Arkkio torques."""
    if nonlinear:
        # nu(b^2) through the points (B_k^2, H_k/B_k); nu(0) taken as nu at the first point above 0
        materials = (f"b2() = {{0, {', '.join(repr(b * b) for b in B_1010[1:])}}};\n"
                     f"  nv() = {{{H_1010[1] / B_1010[1]}, {', '.join(repr(h / b) for b, h in zip(B_1010[1:], H_1010[1:]))}}};\n"
                     "  nu_s[] = InterpolationLinear[SquNorm[$1]]{ ListAlt[b2(), nv()] };\n"
                     "  dnu_s[] = dInterpolationLinear[SquNorm[$1]]{ ListAlt[b2(), nv()] };\n"
                     "  nu[Steel] = nu_s[$1];\n  dhdb[] = 2*dnu_s[$1#1] * SquDyadicProduct[#1];")
        stiffness = ("Galerkin { [ nu[{d a}] * Dof{d a}, {d a} ]; In Domain; Jacobian Vol; Integration Gauss3; }\n"
                     "      Galerkin { JacNL [ dhdb[{d a}] * Dof{d a}, {d a} ]; In Steel; Jacobian Vol; Integration Gauss3; }")
        source = "Galerkin { [ -nu[] * br[], {d a} ]; In Magnets; Jacobian Vol; Integration Gauss3; }"
        resolution = "InitSolution[A]; IterativeLoop[60, 1e-8, 1] { GenerateJac[A]; SolveJac[A]; }"
        nu_lin = ""
    else:
        materials = ""
        nu_lin = f"nu[Steel] = 1/(mu0*{mu_steel!r});"
        stiffness = "Galerkin { [ nu[] * Dof{d a}, {d a} ]; In Domain; Jacobian Vol; Integration Gauss3; }"
        source = "Galerkin { [ -nu[] * br[], {d a} ]; In Magnets; Jacobian Vol; Integration Gauss3; }"
        resolution = "Generate[A]; Solve[A];"
    reg = REGIONS
    return f"""
Group {{
  Air = Region[{{{reg['air']}}}]; GapIn = Region[{{{reg['gap_inner']}}}]; GapOut = Region[{{{reg['gap_outer']}}}];
  Steel = Region[{{{reg['steel']}}}];
  PMout = Region[{{{reg['pm_sun_out']}, {reg['pm_ring_out']}}}]; PMin = Region[{{{reg['pm_sun_in']}, {reg['pm_ring_in']}}}];
  Magnets = Region[{{PMout, PMin}}];
  Domain = Region[{{Air, GapIn, GapOut, Steel, Magnets}}];
  Boundary = Region[{{{BOUNDARY}}}];
}}
Function {{
  mu0 = 4e-7*Pi;
  nu[Region[{{Air, GapIn, GapOut}}]] = 1/mu0;
  nu[Magnets] = 1/(mu0*{d.get('mu_r_pm', 1.05)!r});
  {nu_lin}
  {materials}
  br[PMout] = {d['Br']!r} * XYZ[]/Norm[XYZ[]];
  br[PMin] = -{d['Br']!r} * XYZ[]/Norm[XYZ[]];
  Tm[] = ( SquDyadicProduct[$1] - SquNorm[$1] * TensorDiag[0.5, 0.5, 0.5] ) / mu0;
}}
Constraint {{ {{ Name Dir; Case {{ {{ Region Boundary; Value 0.; }} }} }} }}
FunctionSpace {{
  {{ Name Sa; Type Form1P;
    BasisFunction {{ {{ Name se; NameOfCoef ae; Function BF_PerpendicularEdge; Support Domain; Entity NodesOf[All]; }} }}
    Constraint {{ {{ NameOfCoef ae; EntityType NodesOf; NameOfConstraint Dir; }} }} }}
}}
Jacobian {{ {{ Name Vol; Case {{ {{ Region All; Jacobian Vol; }} }} }} }}
Integration {{ {{ Name Gauss3; Case {{ {{ Type Gauss; Case {{ {{ GeoElement Triangle; NumberOfPoints 3; }} }} }} }} }} }}
Formulation {{
  {{ Name MS; Type FemEquation;
    Quantity {{ {{ Name a; Type Local; NameOfSpace Sa; }} }}
    Equation {{
      {stiffness}
      {source}
    }}
  }}
}}
Resolution {{ {{ Name MS; System {{ {{ Name A; NameOfFormulation MS; }} }}
  Operation {{ {resolution} SaveSolution[A]; }} }} }}
PostProcessing {{ {{ Name MS; NameOfFormulation MS; Quantity {{
  {{ Name Tin; Value {{ Integral {{ [ CompZ[ XYZ[] /\\ (Tm[{{d a}}] * XYZ[]) ] * 2*{d['L']!r}/({R[3]!r}^2-{R[2]!r}^2) ];
     In GapIn; Jacobian Vol; Integration Gauss3; }} }} }}
  {{ Name Tout; Value {{ Integral {{ [ CompZ[ XYZ[] /\\ (Tm[{{d a}}] * XYZ[]) ] * 2*{d['L']!r}/({R[5]!r}^2-{R[4]!r}^2) ];
     In GapOut; Jacobian Vol; Integration Gauss3; }} }} }}
}} }} }}
PostOperation {{ {{ Name Torque; NameOfPostProcessing MS; Operation {{
  Print[ Tin[GapIn], OnGlobal, Format Table, File "Tin.txt" ];
  Print[ Tout[GapOut], OnGlobal, Format Table, File "Tout.txt" ];
}} }} }}
"""


def solve(design_mm: dict, theta_s_deg: float = 0.0, theta_r_deg: float | None = None, nonlinear: bool = False,
          mu_steel: float = 4000.0, h_gap_mm: float = 0.25, h_mm: float = 2.0, timeout: float = 600) -> dict:
    """Torques of a design by GetDP. theta_r_deg None: 90 electrical degrees of the ring."""
    d = to_si(design_mm)
    if theta_r_deg is None:
        theta_r_deg = 90.0 / d["nr"] - theta_s_deg * d["ns"] / d["nr"]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        w = Path(tmp)
        ne = mesh(d, math.radians(theta_s_deg), math.radians(theta_r_deg), w / "pmg.msh", h_gap_mm * 1e-3, h_mm * 1e-3)
        (w / "pmg.pro").write_text(problem(d, radii(d), nonlinear, mu_steel))
        t1 = time.perf_counter()
        out = subprocess.run(["getdp", "pmg.pro", "-msh", "pmg.msh", "-solve", "MS", "-pos", "Torque", "-v", "2"],
                             cwd=w, capture_output=True, text=True, timeout=timeout)
        t_getdp = time.perf_counter() - t1
        if out.returncode:
            raise RuntimeError(f"getdp failed: {out.stdout[-1500:]} {out.stderr[-1500:]}")
        t_in = float((w / "Tin.txt").read_text().split()[-1])
        t_out = float((w / "Tout.txt").read_text().split()[-1])
    # the inner band carries the torque on the sun; the outer band's Maxwell torque acts on sun and
    # carrier together, i.e. minus the torque on the ring (the three sum to zero)
    return dict(T_sun_Nm=t_in, T_ring_Nm=-t_out, elements=ne, getdp_seconds=t_getdp,
                total_seconds=time.perf_counter() - t0, theta_s_deg=theta_s_deg, theta_r_deg=theta_r_deg,
                nonlinear=nonlinear)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design")
    ap.add_argument("--theta-s", type=float, default=0.0)
    ap.add_argument("--theta-r", type=float, default=None)
    ap.add_argument("--nonlinear", action="store_true")
    ap.add_argument("--mu-steel", type=float, default=4000.0)
    ap.add_argument("--h-gap", type=float, default=0.25, help="element size in the gaps (mm)")
    ap.add_argument("--h", type=float, default=2.0, help="element size away from the gaps (mm)")
    a = ap.parse_args()
    print(json.dumps(solve(json.loads(Path(a.design).read_text()), a.theta_s, a.theta_r, a.nonlinear, a.mu_steel,
                           a.h_gap, a.h)))


if __name__ == "__main__":
    main()
