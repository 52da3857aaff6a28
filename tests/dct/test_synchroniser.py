"""Synchroniser engagement (§3.3.2): synchronisation time from Eq. 3.4, phases, momentum, blocking."""
import math

import pytest

from drivetrain.dct.synchroniser import PHASES, SynchroniserParams, engage
from drivetrain.errors import InputError, SolverError

P = SynchroniserParams()
U_HOLD = 11e-3                                  # piston held beyond the end stop x_end = 9.12 mm


def hold(t):
    return U_HOLD


def test_synchronisation_time_from_cone_torque():
    """Done-when: with the sleeve blocked the fork force is constant, F = k_f (u - x_ring - clearance);
    the cone torque of Eq. 3.4 then brings the two inertias together in t = J_eff dw / T_s."""
    Jg, Jh, wg, wh = 0.012, 0.8, 260.0, 180.0
    e = engage(P, hold, J_gear=Jg, J_hub=Jh, omega_gear0=wg, omega_hub0=wh)
    t_block = e.phase_start("sync")
    t_sync = e.phase_start("ring_index")
    F = P.fork_stiffness * (U_HOLD - P.x_ring - P.finger_clearance)
    Ts = F * 2 * P.cone_mean_radius * P.cone_mu / (2 * math.sin(math.radians(P.cone_half_angle_deg)))
    J_eff = Jg * Jh / (Jg + Jh)
    assert t_sync - t_block == pytest.approx(J_eff * (wg - wh) / Ts, rel=1e-6)
    assert [ev["name"] for ev in e.events][:2] == ["ring_contact", "synchronised"]
    assert not e.block_through
    # no external torque: the angular momentum of gear + hub is kept through cone, cams and dogs
    w_final = (Jg * wg + Jh * wh) / (Jg + Jh)
    assert e.omega_gear[-1] == pytest.approx(w_final, rel=1e-9)
    assert e.omega_hub[-1] == pytest.approx(w_final, rel=1e-9)
    assert e.x[-1] == pytest.approx(P.x_end)
    # phases in order, each entered once
    starts = [e.phase_start(name) for name in PHASES]
    seen = [s for s in starts if s is not None]
    assert seen == sorted(seen) and e.phase[-1] == PHASES.index("engaged")


def test_double_bump_depends_on_dog_alignment():
    """Dogs met inside the backlash: no second bump; met on a chamfer: a dog impact and indexing."""
    # the dogs' angle relative to the sleeve integrates the slip until free flight and does not act
    # before: shifting the initial angle shifts the offset at the dogs by the same amount
    kw = dict(J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0)
    e0 = engage(P, hold, phi0=0.0, **kw)
    off0 = next(ev["offset"] for ev in e0.events if ev["name"] in ("dog_pass", "dog_contact"))
    aligned = -off0
    e1 = engage(P, hold, phi0=aligned, **kw)
    names1 = [ev["name"] for ev in e1.events]
    assert "dog_pass" in names1 and "dog_contact" not in names1
    e2 = engage(P, hold, phi0=aligned + 0.05, **kw)
    contact = [ev for ev in e2.events if ev["name"] == "dog_contact"]
    assert contact and contact[0]["offset"] == pytest.approx(0.05, abs=2e-3) and contact[0]["impulse"] > 0
    # after indexing the sleeve teeth sit at the edge of the dog backlash
    assert abs(e2.dog_index) == pytest.approx(math.radians(P.dog_backlash_deg) / 2, abs=1e-3)
    assert e2.phase_start("dog_index") is not None


def test_block_through_when_the_cone_cannot_block():
    weak = SynchroniserParams(cone_mu=0.01)      # T_s/F = 2.8e-3 m < T_i/F = 1.5e-2 m
    assert weak.cone_torque(1.0) < weak.index_torque(1.0)
    e = engage(weak, hold, J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0)
    assert e.block_through and "block_through" in [ev["name"] for ev in e.events]


def test_bad_parameters_and_short_stroke():
    with pytest.raises(InputError, match="synchroniser.x_dog"):
        SynchroniserParams(x_dog=2e-3)
    with pytest.raises(InputError, match="synchroniser.cone_half_angle_deg"):
        SynchroniserParams(cone_half_angle_deg=0.0)
    with pytest.raises(InputError, match="synchroniser.inertia"):
        engage(P, hold, J_gear=-1.0, J_hub=1.0, omega_gear0=1.0, omega_hub0=0.0)
    with pytest.raises(SolverError, match="not engaged"):
        engage(P, lambda t: 5e-3, J_gear=0.01, J_hub=1.0, omega_gear0=200.0, omega_hub0=150.0, t_end=0.1)
