"""Synchroniser engagement (§3.3.2) with the component and state machine of the driveline:
synchronisation time from Eq. 3.4, momentum, dog alignment and the second bump, block-through,
compiled against the NumPy reference path, bad input."""
import math

import numpy as np
import pytest

from drivetrain.dct.synchroniser import PHASES, SynchroniserParams, engage
from drivetrain.errors import InputError, SolverError

P = SynchroniserParams()
U_HOLD = 11e-3                                  # piston held beyond the end stop x_end = 9.12 mm


def hold(t):
    return U_HOLD


def ramped(t):
    """A piston moving at 0.1 m/s to 11 mm: the sleeve reaches the ring and the dogs gently."""
    return min(U_HOLD, 0.1 * t)


def test_synchronisation_time_from_cone_torque():
    """Done-when: sleeve at rest on the ring, piston held: the fork force is constant and, in series with
    the chamfer contact (axial stiffness k_c sin^2(theta)), F = k_eff (u - x_ring - clearance); the cone
    torque of Eq. 3.4, T_s = F d_r mu / (2 sin alpha), brings the two inertias together in
    t = J_eff dw / T_s (closed form)."""
    Jg, Jh, wg, wh = 0.012, 0.8, 260.0, 180.0
    e = engage(P, hold, J_gear=Jg, J_hub=Jh, omega_gear0=wg, omega_hub0=wh, x0=P.x_ring - 1e-7)
    t_block = next(ev["t"] for ev in e.events if ev["name"] == "ring_contact")
    t_sync = next(ev["t"] for ev in e.events if ev["name"] == "synchronised")
    k_axial = P.contact_stiffness * math.sin(P.theta) ** 2
    F = (U_HOLD - P.x_ring - P.finger_clearance) / (1 / P.fork_stiffness + 1 / k_axial)
    Ts = F * 2 * P.cone_mean_radius * P.cone_mu / (2 * math.sin(math.radians(P.cone_half_angle_deg)))
    J_eff = Jg * Jh / (Jg + Jh)
    assert t_sync - t_block == pytest.approx(J_eff * (wg - wh) / Ts, rel=1e-3)
    assert [ev["name"] for ev in e.events][:3] == ["ring_contact", "synchronised", "ring_passed"]
    assert not e.block_through
    # no external torque: the angular momentum of gear + hub is kept through cone, cams and dogs
    # (a linear invariant, which the BDF integrator and its dense output keep to rounding)
    L0 = Jg * wg + Jh * wh
    L = Jg * e.omega_gear + Jh * e.omega_hub
    assert np.max(np.abs(L / L0 - 1)) < 1e-9
    # at the end the sleeve rests on the end stop, pressed by the fork (compression F / k_c)
    F_end = P.fork_stiffness * (U_HOLD - P.x_end - P.finger_clearance)
    assert e.x[-1] == pytest.approx(P.x_end + F_end / P.contact_stiffness, abs=2e-6)
    # the phases come in their order and the last one is "engaged"
    first = [e.phase_start(name) for name in ("free", "blocked", "ring_index", "free_fly")]
    assert first == sorted(first) and e.phase[-1] == PHASES.index("engaged")


def test_double_bump_depends_on_dog_alignment():
    """Dogs met inside the backlash: they pass (no second bump); met on a chamfer: a dog impact (the
    second bump: an axial force peak several times the end-stop one) and the cam turns the gear."""
    kw = dict(J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0)
    e0 = engage(P, ramped, **kw)
    off0 = next(ev["offset"] for ev in e0.events if ev["name"] in ("dog_pass", "dog_contact"))
    # the dogs' angle relative to the sleeve integrates the motion until free flight and the initial
    # angle does not act before: shifting phi0 shifts the offset at the dogs by the same amount
    aligned = -off0
    e1 = engage(P, ramped, phi0=aligned, **kw)
    names1 = [ev["name"] for ev in e1.events]
    assert "dog_pass" in names1 and "dog_contact" not in names1
    e2 = engage(P, ramped, phi0=aligned + 0.05, **kw)
    contact = [ev for ev in e2.events if ev["name"] == "dog_contact"]
    assert contact and contact[0]["offset"] == pytest.approx(0.05, abs=2e-3)
    assert "dogs_indexed" in [ev["name"] for ev in e2.events]
    assert e2.phase_start("dog_index") is not None and e1.phase_start("dog_index") is None
    assert e2.axial_force.max() > 2 * e1.axial_force.max()
    # once the dogs are in, the sleeve teeth stay within the dog backlash
    assert abs(e2.dog_index) <= P.dog_half * (1 + 1e-6)


def test_block_through_when_the_cone_cannot_block():
    weak = SynchroniserParams(cone_mu=0.01)      # T_s/F = 2.8e-3 m < T_i/F = 1.5e-2 m
    assert weak.cone_torque(1.0) < weak.index_torque(1.0) and not weak.blocks
    e = engage(weak, ramped, J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0)
    assert e.block_through and "block_through" in [ev["name"] for ev in e.events]
    assert "synchronised" not in [ev["name"] for ev in e.events]


def test_compiled_and_reference_paths_agree():
    """The same engagement through the numba kernels + compiled BDF and through the NumPy kernels +
    SciPy's BDF: the same events, at the same times (within 10 us), the same final speeds."""
    kw = dict(J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0, t_end=0.12)
    a = engage(P, ramped, kernel="compiled", **kw)
    b = engage(P, ramped, kernel="reference", **kw)
    assert [ev["name"] for ev in a.events] == [ev["name"] for ev in b.events]
    np.testing.assert_allclose([ev["t"] for ev in a.events], [ev["t"] for ev in b.events], atol=1e-5)
    # up to the dogs the histories agree closely; after, the gear rattles in its dog backlash
    t_dog = next(ev["t"] for ev in a.events if ev["name"] in ("dog_pass", "dog_contact"))
    before = a.t < t_dog
    np.testing.assert_allclose(a.omega_gear[before], b.omega_gear[before], rtol=1e-4)
    np.testing.assert_allclose(a.x[before], b.x[before], atol=2e-6)
    assert a.omega_hub[-1] == pytest.approx(b.omega_hub[-1], rel=1e-6)


def test_bad_parameters_and_short_stroke():
    with pytest.raises(InputError, match="synchroniser.x_dog"):
        SynchroniserParams(x_dog=2e-3)
    with pytest.raises(InputError, match="synchroniser.cone_half_angle_deg"):
        SynchroniserParams(cone_half_angle_deg=0.0)
    with pytest.raises(InputError, match="synchroniser.contact_stiffness"):
        SynchroniserParams(contact_stiffness=-1.0)
    with pytest.raises(InputError, match="synchroniser.inertia"):
        engage(P, hold, J_gear=-1.0, J_hub=1.0, omega_gear0=1.0, omega_hub0=0.0)
    with pytest.raises(SolverError, match="not engaged"):
        engage(P, lambda t: 5e-3, J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0, t_end=0.1)


def test_the_guards_are_the_quantities_the_transition_table_names():
    """The one table (components.SYNC_TABLE) drives both sides: for every mode the compiled and the
    NumPy guards of a synchroniser equal the two quantities the table names, computed here by hand
    from the sleeve position, speeds and references; and each transition, fired from that mode,
    lands in one of the modes the table lists for it (on_event checks that on every event)."""
    from drivetrain.dct import components as C
    from drivetrain.dct.network import guards
    from drivetrain.dct.synchroniser import SyncUnit, tiny_network

    p = SynchroniserParams()
    net, y0, _ = tiny_network(p)
    m = net.model()
    rng = np.random.default_rng(5)
    zo = 0
    seen = set()
    for mode in range(len(C.SYNC_MODES)):
        for trial in range(5):
            y = y0.copy()
            y[:3] = rng.uniform(-0.3, 0.3, 3) * np.array([1, 1, 0.03])    # gear, hub angles (rad), sleeve (m)
            y[3:6] = rng.uniform(-50, 50, 3) * np.array([1, 1, 0.001])
            z = np.array(net.z0, float)
            z[zo + C.Z_MODE], z[zo + C.Z_SIDE] = mode, rng.choice([-1.0, 1.0])
            z[zo + C.Z_SLIP], z[zo + C.Z_SIGMA] = rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0])
            z[zo + C.Z_PHIREF], z[zo + C.Z_TRAVEL] = rng.uniform(-1, 1), rng.uniform(0, 0.1)
            z[zo + C.Z_BT], z[zo + C.Z_ENGAGED] = rng.integers(0, 2), rng.integers(0, 2)
            z[zo + C.Z_XBASE] = rng.uniform(0, 0.01)
            side, x = z[zo + C.Z_SIDE], y[2]
            sx = side * x
            slip = y[3] - y[4]                            # the tiny network's gear sits on both sides
            turned = z[zo + C.Z_SIGMA] * (y[0] - y[1] - z[zo + C.Z_PHIREF]) - z[zo + C.Z_TRAVEL]
            by_hand = {C.Q_NEVER: -1.0, C.Q_RING: abs(x) - p.x_ring, C.Q_SYNC: -z[zo + C.Z_SLIP] * slip,
                       C.Q_RING_CAM: (sx - z[zo + C.Z_XBASE] - p.ring_index_travel) if z[zo + C.Z_BT] else turned,
                       C.Q_DOGS: sx - p.x_dog, C.Q_DOG_CAM: turned,
                       C.Q_END: -1.0 if z[zo + C.Z_ENGAGED] else sx - p.x_end,
                       C.Q_BACK_RING: p.x_ring - p.ring_hysteresis - sx, C.Q_BACK_DOG: p.x_dog - p.dog_hysteresis - sx}
            want = [by_hand[C.SYNC_TABLE[mode][k][0]] for k in range(2)]
            for compiled in (True, False):
                g = guards(m, len(net.guard_names), 0.0, y, z, compiled=compiled)
                np.testing.assert_allclose(g[:2], want, rtol=1e-12, atol=1e-15)
            unit = SyncUnit("sync 1", 1, p, 2, 1, 0, 0, zo, 0, net.nq, ("", "gear"))
            for k in range(2):
                if C.SYNC_TABLE[mode][k][1]:
                    zz = z.copy()
                    rec = unit.on_event(k, 0.0, y, zz)
                    assert C.SYNC_MODES.index(rec["mode"]) in C.SYNC_TABLE[mode][k][2]
                    seen.add((mode, k))
    assert len(seen) == 11                                # every transition of the table fired
