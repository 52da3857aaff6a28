#!/usr/bin/env python3
"""An independent 3D reference for the torques of a short coaxial magnetic gear: gmsh meshes half the
gear (mid-plane to one end, with air beyond it) and GetDP (Debian package ``getdp``) solves the
magnetic scalar potential on it, so that tests/magnetics/test_fem3d.py compares drivetrain's 3D FEM
(NGSolve on Netgen meshes) with it. It shares nothing with drivetrain's mesh or solver, only the
conventions below (those of getdp_pmg.py, the 2D reference, extruded).

Geometry (mm in DESIGN.json, SI inside): the radial stack from the bore as in 2D (sun yoke, sun
magnets, inner gap, steel poles of half their pitch with pole 0 on the x axis, outer gap, ring magnets,
ring yoke), from z = 0 (the mid-plane) to L/2; air beyond the end to z = L/2 + Z_AIR and out to
R_ext + Z_AIR. Magnets radial, alternating, the first sun (ring) magnet north-out from theta_s
(theta_r), mu_r 1.05; steel linear (mu_r).

Formulation: H = -grad phi, int mu grad phi . grad v = int Br . grad v, second-order hierarchical
nodal elements (BF_Node + BF_Node_2E); the mid-plane carries the natural condition (B_z = 0: the
field of the whole gear is even in z), phi = 0 on the outer boundary; conjugate gradients with an
incomplete-Cholesky preconditioner (PETSc). Torques: the Maxwell stress averaged over the volume of
each air-gap shell, taken over the whole height of the model, times two for the two halves:
T = 2/(r_o - r_i) int r B_r B_theta / mu0 dV.

    python tests/reference/getdp_pmg3d.py DESIGN.json [--theta-s DEG] [--theta-r DEG] [--mu-steel MU]
        [--h-gap MM] [--h MM] [--z-air MM]

Prints one JSON line: T_sun_Nm, T_ring_Nm, elements, getdp_seconds, total_seconds.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from getdp_pmg import _region as _region_2d  # noqa: E402  (the 2D reference's conventions)
from getdp_pmg import available, radii, to_si  # noqa: E402,F401

REGIONS = {"air": 1, "gap_inner": 2, "gap_outer": 3, "steel": 4, "pm_sun_out": 5, "pm_sun_in": 6,
           "pm_ring_out": 7, "pm_ring_in": 8, "outside": 9}
BOUNDARY = 100


def _region(R, r, a, z, hz, th_s, th_r, ns, nr, q, r_sh) -> str:
    """The 2D reference's regions, with the gap shells over the whole height, the shell outside the
    ring yoke (the whole gear's torque) and air above the gear's end."""
    if R[2] < r < R[3] or R[4] < r < R[5]:
        return _region_2d(R, r, a, th_s, th_r, ns, nr, q)
    if R[7] < r < r_sh:
        return "outside"
    if z > hz:
        return "air"
    return _region_2d(R, r, a, th_s, th_r, ns, nr, q)


def mesh(d: dict, th_s: float, th_r: float, path: Path, h_gap: float, h: float, z_air: float) -> tuple[int, float]:
    """Mesh half the gear at rotor angles th_s, th_r (rad, carrier at 0) into a gmsh 2.2 file; returns
    the number of tetrahedra and the outer radius of the shell outside the ring yoke."""
    import gmsh

    R = radii(d)
    hz = d["L"] / 2
    z_top, r_air = hz + z_air, R[7] + z_air
    r_sh = R[7] + d["gap"]
    ns, nr, q = d["ns"], d["nr"], d["q"]
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Verbosity", 0)
        gmsh.option.setNumber("General.NumThreads", 2)
        gmsh.model.add("pmg3d")
        occ = gmsh.model.occ
        vols = [occ.addCylinder(0, 0, 0, 0, 0, hz, r) for r in (R[0], R[1], R[6])]
        vols += [occ.addCylinder(0, 0, 0, 0, 0, z_top, r) for r in (R[2], R[3], R[4], R[5], R[7], r_sh, r_air)]

        def wall(a, r1, r2):
            ln = occ.addLine(occ.addPoint(r1 * math.cos(a), r1 * math.sin(a), 0),
                             occ.addPoint(r2 * math.cos(a), r2 * math.sin(a), 0))
            return [t for dim, t in occ.extrude([(1, ln)], 0, 0, hz) if dim == 2]

        walls = []
        for k in range(2 * ns):
            walls += wall(th_s + k * math.pi / ns, R[1], R[2])
        for k in range(2 * nr):
            walls += wall(th_r + k * math.pi / nr, R[5], R[6])
        pitch = 2 * math.pi / q
        for k in range(q):
            for s in (-1, 1):
                walls += wall(k * pitch + s * pitch / 4, R[3], R[4])
        occ.addCylinder(0, 0, 0, 0, 0, hz, R[7], 999)      # the end plane z = hz inside the gear
        occ.fragment([(3, t) for t in vols] + [(3, 999)], [(2, t) for t in walls])
        occ.synchronize()
        groups: dict[str, list[int]] = {k: [] for k in REGIONS}
        for _, tag in gmsh.model.getEntities(3):
            x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(3, tag)
            x, y, z = occ.getCenterOfMass(3, tag)
            r = math.hypot(x, y)
            zc = 0.5 * (z0 + z1)
            if r < 1e-6 * R[7]:          # a full shell: its radii from its volume and outer radius
                ro = max(abs(x0), abs(x1), abs(y0), abs(y1))
                vol = occ.getMass(3, tag)
                ri = math.sqrt(max(ro * ro - vol / (math.pi * (z1 - z0)), 0.0))
                r, a = 0.5 * (ri + ro), 0.0
            else:
                a = math.atan2(y, x)
            groups[_region(R, r, a, zc, hz, th_s, th_r, ns, nr, q, r_sh)].append(tag)
        for name, tags in groups.items():
            if tags:
                gmsh.model.addPhysicalGroup(3, tags, REGIONS[name])
        outer = []
        for _, t in gmsh.model.getEntities(2):
            x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, t)
            if abs(z0 - z_top) < 1e-9 and abs(z1 - z_top) < 1e-9 or max(abs(x0), abs(x1)) > r_air * (1 - 1e-6):
                outer.append(t)
        gmsh.model.addPhysicalGroup(2, outer, BOUNDARY)
        f = gmsh.model.mesh.field
        fid = f.add("MathEval")
        # h_gap in the gap region (R2 .. R5) up to the gear's end, growing linearly away from it
        mid, width = 0.5 * (R[2] + R[5]), 0.5 * (R[5] - R[2])
        f.setString(fid, "F", f"{h_gap} + {h}*Min(1, Max(0, Abs(Sqrt(x*x+y*y)-{mid})-{width})/{width} "
                              f"+ Max(0, z-{hz})/{width})")
        f.setAsBackgroundMesh(fid)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm3D", 10)       # HXT (parallel Delaunay)
        gmsh.model.mesh.generate(3)
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.write(str(path))
        return len(gmsh.model.mesh.getElementsByType(4)[0]), r_sh
    finally:
        gmsh.finalize()


def problem(d: dict, R: list[float], mu_steel: float, r_sh: float) -> str:
    reg = REGIONS
    torque = ("CompZ[ rho[] /\\ (Tm[-mu[]*{{d phi}} + br[]] * rho[]/Norm[rho[]]) ] * 2/({w!r})")
    return f"""
Group {{
  Air = Region[{{{reg['air']}}}]; GapIn = Region[{{{reg['gap_inner']}}}]; GapOut = Region[{{{reg['gap_outer']}}}];
  Outside = Region[{{{reg['outside']}}}]; Steel = Region[{{{reg['steel']}}}];
  PMout = Region[{{{reg['pm_sun_out']}, {reg['pm_ring_out']}}}]; PMin = Region[{{{reg['pm_sun_in']}, {reg['pm_ring_in']}}}];
  Magnets = Region[{{PMout, PMin}}];
  NonMagnets = Region[{{Air, GapIn, GapOut, Outside, Steel}}];
  Domain = Region[{{NonMagnets, Magnets}}];
  Boundary = Region[{{{BOUNDARY}}}];
}}
Function {{
  mu0 = 4e-7*Pi;
  mu[Region[{{Air, GapIn, GapOut, Outside}}]] = mu0;
  mu[Magnets] = mu0*{d.get('mu_r_pm', 1.05)!r};
  mu[Steel] = mu0*{mu_steel!r};
  rho[] = Vector[X[], Y[], 0];
  br[PMout] = {d['Br']!r} * rho[]/Norm[rho[]];
  br[PMin] = -{d['Br']!r} * rho[]/Norm[rho[]];
  br[NonMagnets] = Vector[0, 0, 0];
  Tm[] = ( SquDyadicProduct[$1] - SquNorm[$1] * TensorDiag[0.5, 0.5, 0.5] ) / mu0;
}}
Constraint {{ {{ Name Dir; Case {{ {{ Region Boundary; Value 0.; }} }} }} }}
FunctionSpace {{
  {{ Name Hphi; Type Form0;
    BasisFunction {{
      {{ Name sn; NameOfCoef pn; Function BF_Node; Support Domain; Entity NodesOf[All]; }}
      {{ Name se; NameOfCoef pe; Function BF_Node_2E; Support Domain; Entity EdgesOf[All]; }} }}
    Constraint {{ {{ NameOfCoef pn; EntityType NodesOf; NameOfConstraint Dir; }}
                 {{ NameOfCoef pe; EntityType EdgesOf; NameOfConstraint Dir; }} }} }}
}}
Jacobian {{ {{ Name Vol; Case {{ {{ Region All; Jacobian Vol; }} }} }} }}
Integration {{ {{ Name I4; Case {{ {{ Type Gauss; Case {{ {{ GeoElement Tetrahedron; NumberOfPoints 4; }} }} }} }} }} }}
Formulation {{
  {{ Name MS; Type FemEquation;
    Quantity {{ {{ Name phi; Type Local; NameOfSpace Hphi; }} }}
    Equation {{
      Galerkin {{ [ mu[] * Dof{{d phi}}, {{d phi}} ]; In Domain; Jacobian Vol; Integration I4; }}
      Galerkin {{ [ -br[], {{d phi}} ]; In Magnets; Jacobian Vol; Integration I4; }}
    }}
  }}
}}
Resolution {{ {{ Name MS; System {{ {{ Name A; NameOfFormulation MS; }} }}
  Operation {{ Generate[A]; Solve[A]; SaveSolution[A]; }} }} }}
PostProcessing {{ {{ Name MS; NameOfFormulation MS; Quantity {{
  {{ Name Tin; Value {{ Integral {{ [ {torque.format(w=R[3] - R[2])} ]; In GapIn; Jacobian Vol; Integration I4; }} }} }}
  {{ Name Tout; Value {{ Integral {{ [ {torque.format(w=R[5] - R[4])} ]; In GapOut; Jacobian Vol; Integration I4; }} }} }}
  {{ Name Tx; Value {{ Integral {{ [ {torque.format(w=r_sh - R[7])} ]; In Outside; Jacobian Vol; Integration I4; }} }} }}
}} }} }}
PostOperation {{ {{ Name Torque; NameOfPostProcessing MS; Operation {{
  Print[ Tin[GapIn], OnGlobal, Format Table, File "Tin.txt" ];
  Print[ Tout[GapOut], OnGlobal, Format Table, File "Tout.txt" ];
  Print[ Tx[Outside], OnGlobal, Format Table, File "Tx.txt" ];
}} }} }}
"""


def solve(design_mm: dict, theta_s_deg: float = 0.0, theta_r_deg: float | None = None, mu_steel: float = 1000.0,
          h_gap_mm: float = 1.0, h_mm: float = 5.0, z_air_mm: float = 20.0, timeout: float = 1800) -> dict:
    """Torques (N m, whole gear) of a design by GetDP in 3D. theta_r_deg None: 90 electrical degrees
    of the ring."""
    d = to_si(design_mm)
    if theta_r_deg is None:
        theta_r_deg = 90.0 / d["nr"] - theta_s_deg * d["ns"] / d["nr"]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        w = Path(tmp)
        ne, r_sh = mesh(d, math.radians(theta_s_deg), math.radians(theta_r_deg), w / "pmg.msh", h_gap_mm * 1e-3,
                        h_mm * 1e-3, z_air_mm * 1e-3)
        (w / "pmg.pro").write_text(problem(d, radii(d), mu_steel, r_sh))
        t1 = time.perf_counter()
        out = subprocess.run(["getdp", "pmg.pro", "-msh", "pmg.msh", "-solve", "MS", "-pos", "Torque", "-v", "2",
                              "-ksp_type", "cg", "-pc_type", "icc", "-ksp_rtol", "1e-10"],
                             cwd=w, capture_output=True, text=True, timeout=timeout)
        t_getdp = time.perf_counter() - t1
        if out.returncode:
            raise RuntimeError(f"getdp failed: {out.stdout[-1500:]} {out.stderr[-1500:]}")
        t_in, t_out, t_x = (float((w / f"{n}.txt").read_text().split()[-1]) for n in ("Tin", "Tout", "Tx"))
    # inner shell: the torque on the sun; outer shell: on sun and carrier; the shell outside the
    # ring yoke: on the whole gear (zero)
    return dict(T_sun_Nm=t_in, T_ring_Nm=t_x - t_out, T_total_Nm=t_x, elements=ne, getdp_seconds=t_getdp,
                total_seconds=time.perf_counter() - t0, theta_s_deg=theta_s_deg, theta_r_deg=theta_r_deg)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design")
    ap.add_argument("--theta-s", type=float, default=0.0)
    ap.add_argument("--theta-r", type=float, default=None)
    ap.add_argument("--mu-steel", type=float, default=1000.0)
    ap.add_argument("--h-gap", type=float, default=1.0, help="element size in the gaps (mm)")
    ap.add_argument("--h", type=float, default=5.0, help="size growth away from the gaps (mm)")
    ap.add_argument("--z-air", type=float, default=20.0, help="air beyond the gear's end (mm)")
    a = ap.parse_args()
    print(json.dumps(solve(json.loads(Path(a.design).read_text()), a.theta_s, a.theta_r, a.mu_steel, a.h_gap, a.h,
                           a.z_air)))


if __name__ == "__main__":
    main()
