"""The DCT component network (issue: compiled, faster than real time, high-rate outputs, batches):
compiled against the NumPy reference kernels in every synchroniser phase combination, every
component's Jacobian against central differences, the default manoeuvre by both paths, the energy
balance at 25.6 kHz output, output windows, batches."""
import copy
import itertools
import json
import tomllib

import numpy as np
import pytest
from conftest import EXAMPLES

from drivetrain.config import validate
from drivetrain.dct import components as C
from drivetrain.dct import study as S
from drivetrain.dct.config import DCTStudy
from drivetrain.dct.driveline import build, initial_state
from drivetrain.dct.model import build_params, manoeuvre_of
from drivetrain.dct.network import M_SPRING, TYPES, rhs
from drivetrain.errors import InputError
from drivetrain.runner import Runner

BASE = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())


def cfg(**sections):
    d = copy.deepcopy(BASE)
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return validate(DCTStudy, d)


@pytest.fixture(scope="module")
def dct():
    c = cfg()
    p = build_params(c)
    inputs, actions, c_lock, _ = manoeuvre_of(c, p)
    d = build(p, inputs, actions, c_lock)
    initial_state(d)
    return d


def random_point(dct, rng, modes, clutch_phases):
    """A state near the contacts (so that each is open or closed at random) and the discrete states
    of the given synchroniser modes and clutch phases, with random references and flags."""
    net, p = dct.net, dct.params
    nq = net.nq
    y0 = initial_state(dct)
    y = y0.copy()
    y[:nq] += rng.normal(0, 2e-3, nq)                    # angles around the drag-preloaded flanks
    y[nq:2 * nq] = rng.normal(150.0, 30.0, nq)
    y[2 * nq:] += rng.normal(0, 1.0, net.n - 2 * nq)
    z = np.array(net.z0, float)
    sp = p.sync
    for u, m in zip(dct.syncs, modes):
        side = rng.choice([-1.0, 1.0])
        base = {C.BLOCKED: sp.x_ring, C.INDEX: sp.x_ring, C.DOGCAM: sp.x_dog, C.DOG: sp.x_end}.get(m, sp.x_ring)
        g = u.gear(side)
        zz = dict(Z_MODE=m, Z_SIDE=side if m != C.FREE else rng.choice([-1.0, 0.0, 1.0]), Z_SLIP=rng.choice([-1.0, 1.0]),
                  Z_PHIREF=y[g] - y[u.hub] + rng.normal(0, 2e-3), Z_TRAVEL=abs(rng.normal(0, 0.02)),
                  Z_SIGMA=rng.choice([-1.0, 1.0]), Z_GAP=y[g] - y[u.hub] + rng.normal(0, 0.01),
                  Z_ENGAGED=float(rng.integers(2)), Z_BT=float(rng.random() < 0.2), Z_XBASE=base)
        for k, v in zz.items():
            z[u.zo + getattr(C, k)] = v
        y[u.sleeve] = side * (base + rng.normal(0, 3e-5))
        y[nq + u.sleeve] = rng.normal(0, 0.05)
    for c, ph in zip(dct.clutches, clutch_phases):
        t0 = rng.uniform(0, 1)
        zz = dict(ZC_PHASE=ph, ZC_T0=t0, ZC_T1=t0 + rng.uniform(0.1, 0.5), ZC_C0=rng.uniform(0, 50),
                  ZC_C1=rng.uniform(0, 100), ZC_S0=rng.normal(0, 30), ZC_A=rng.uniform(80, 150),
                  ZC_B=float(rng.integers(2)), ZC_SG=rng.choice([-1.0, 1.0]))
        for k, v in zz.items():
            z[c.zo + getattr(C, k)] = v
        y[c.s_index] = rng.normal(0, 1.0)
    t = rng.uniform(0.0, 1.0)
    return t, y, z


def test_compiled_and_reference_kernels_agree_in_every_phase_combination(dct):
    """Done-when: the compiled (numba) and the NumPy right-hand sides agree to 1e-12 (relative) on
    random states, in every combination of the six synchroniser modes of the four synchronisers
    (6^4 = 1296), with the clutch controls in random phases. (The Jacobian is one compiled function,
    generated from the kernels: checked against central differences below.)"""
    rng = np.random.default_rng(20261215)
    model = dct.net.model()
    worst = 0.0
    for modes in itertools.product(range(len(C.SYNC_MODES)), repeat=4):
        t, y, z = random_point(dct, rng, modes, rng.integers(0, len(C.CLUTCH_PHASES), 2))
        f1 = rhs(model, t, y, z, compiled=True)
        f2 = rhs(model, t, y, z, compiled=False)
        err = np.max(np.abs(f1 - f2)) / (np.max(np.abs(f2)) + 1e-300)
        worst = max(worst, err)
        assert err < 1e-12, (modes, err)
    assert worst < 1e-12


def single_type(model: tuple, kind: str) -> tuple:
    """The network model with every component table but ``kind`` emptied."""
    out = list(model)
    for i, k in enumerate(TYPES):
        if k != kind:
            out[M_SPRING + 2 * i] = model[M_SPRING + 2 * i][:0]
            out[M_SPRING + 2 * i + 1] = model[M_SPRING + 2 * i + 1][:0]
    return tuple(out)


# the DCT's component types; the magnetic gearbox's (pmg, drive) are checked on its own networks in
# tests/mgbox
DCT_TYPES = [k for k in TYPES if k not in ("pmg", "drive")]


@pytest.mark.parametrize("kind", DCT_TYPES)
def test_component_jacobian_matches_central_differences(dct, kind):
    """Done-when: the Jacobian of every component (generated from its kernel by drivetrain.autodiff: no
    derivative written by hand) agrees with central differences of its right-hand side at every one of
    60 random states in every mode, none skipped (at these steps no kink, a contact closing or a clip,
    falls within +-h)."""
    rng = np.random.default_rng(7 + TYPES.index(kind))
    net = dct.net
    nq, ns = net.nq, net.ns
    model = single_type(net.model(), kind)
    # steps: positions 1e-10 rad / 1e-12 m (contacts deflect ~1e-6), speeds 1e-7, states 1e-9
    h = np.empty(net.n)
    h[:nq] = [1e-12 if b.startswith("sleeve") else 1e-10 for b in net.body_names]
    h[nq:2 * nq] = 1e-7
    h[2 * nq:] = 1e-9
    cols = np.arange(2 * nq + ns)                         # accumulators feed nothing back
    rows = slice(nq, 2 * nq + ns)                         # force and rate rows (kinematic rows are exact)
    for trial in range(60):
        modes = rng.integers(0, len(C.SYNC_MODES), 4)
        t, y, z = random_point(dct, rng, modes, rng.integers(0, len(C.CLUTCH_PHASES), 2))
        f, J = rhs(model, t, y, z, jac=True, compiled=False)
        Jfd = np.zeros_like(J)
        for j in cols:
            e = np.zeros(net.n)
            e[j] = h[j]
            Jfd[:, j] = (rhs(model, t, y + e, z, compiled=False) - rhs(model, t, y - e, z, compiled=False)) / (2 * h[j])
        A, B = J[rows][:, cols], Jfd[rows][:, cols]
        scale = np.max(np.abs(A), axis=1, keepdims=True) + 1e-9
        bad = np.abs(A - B) > 1e-5 * scale + 1e-6 * np.abs(A)
        assert not bad.any(), f"{kind}, point {trial}: entries {np.argwhere(bad)[:5].tolist()} differ"


def by_both_paths(t_end):
    """A manoeuvre of ``t_end`` s by the compiled path and by the NumPy reference + SciPy BDF (the
    reference integrates about 30x slower than real time: 28 s of manoeuvre are 15-20 min of a core)."""
    return {kernel: S.run_variant(dict(cfg=cfg(manoeuvre={"t_end": t_end}, solver={"kernel": kernel, "max_wall_s": 7200})))
            for kernel in ("compiled", "reference")}


CLASH = {"dog_contact", "dogs_rejected", "dogs_indexed", "dog_pass"}


def settled(events):
    """The events without the bounces two integrators at rtol 1e-4 cannot reproduce digit for digit:
    those of a dog clash (dog_contact / dogs_rejected / dogs_indexed: how often the sleeve bounces
    off the dog chamfers depends on the dog offset the free flight leaves), and a sleeve that the
    ring index pushes back over the ring hysteresis and that at once re-synchronises (retract,
    ring_contact, synchronised within 5 ms: in the default manoeuvre the 2nd gear's preselection at
    19.8 s comes within 19 um of the 0.5 mm hysteresis in the compiled path and crosses it in the
    reference)."""
    ev = [e for e in events if e["name"] not in CLASH]
    out, i = [], 0
    while i < len(ev):
        names = [e["name"] for e in ev[i:i + 3]]
        if names == ["retract", "ring_contact", "synchronised"] and ev[i + 2]["t"] - ev[i]["t"] < 5e-3:
            i += 3
            continue
        out.append(ev[i])
        i += 1
    return out


def check_same_run(a, b, sequence, n_min, end_stop_tol=5e-3):
    """The same gear sequence, clutch lock-up times within 1 ms, the same energy balance, and the same
    :func:`settled` events in the same order. Synchronisations get 2 ms (a primary shaft that spins
    free for seconds under drag reaches its ring contact with a slip integrated over that time) and
    the sleeves' end stops ``end_stop_tol`` (a sleeve that bounced in one path only reaches its end
    stop after one dog clash more)."""
    assert a["sequence"] == b["sequence"] == sequence
    ea, eb = settled(a["events"]), settled(b["events"])
    assert [e["name"] for e in ea] == [e["name"] for e in eb]
    for name, tol in (("lock_up", 1e-3), ("synchronised", 2e-3), ("end_stop", end_stop_tol)):
        ta, tb = (np.array([e["t"] for e in ev if e["name"] == name]) for ev in (ea, eb))
        assert ta.size == tb.size and ta.size >= n_min, name
        np.testing.assert_allclose(ta, tb, atol=tol, err_msg=name)
    assert a["energy_error"] < 1e-3 and b["energy_error"] < 1e-3
    assert a["energy_error"] == pytest.approx(b["energy_error"], abs=1e-4)
    assert a["engine_speed_max_rpm"] == pytest.approx(b["engine_speed_max_rpm"], rel=1e-3)


def test_settled_drops_only_the_bounces():
    """The filter of the comparison above: a dog clash and an immediate re-synchronisation go, a
    retract that is not followed by a re-synchronisation within 5 ms stays."""
    ev = [dict(name=n, t=t) for n, t in (("synchronised", 1.0), ("retract", 1.001), ("ring_contact", 1.002),
                                         ("synchronised", 1.003), ("dog_contact", 1.01), ("end_stop", 1.02),
                                         ("retract", 2.0), ("ring_contact", 2.1), ("synchronised", 2.2))]
    assert [e["name"] for e in settled(ev)] == ["synchronised", "end_stop", "retract", "ring_contact", "synchronised"]


def test_launch_and_first_shift_by_both_paths():
    """Done-when (the default run's share of it): the first 5 s of the default manoeuvre (launch,
    clutch lock-up, the 2nd gear's synchronisation with its dog clash and end stop, the 1-2 clutch
    hand-over, the 1st gear released) give the same events and times by both paths. Every event
    and restart path of both integrators is in these 5 s; the full 28 s (below, slow) adds the
    downshifts, whose kernels the phase-combination test above compares point by point."""
    out = by_both_paths(5.0)
    check_same_run(out["compiled"], out["reference"], ["1", "2"], 1)
    names = [e["name"] for e in out["compiled"]["events"]]
    for must in ("launch", "ring_contact", "synchronised", "ring_passed", "end_stop", "hand_over",
                 "dogs_released", "released"):
        assert must in names, must


@pytest.mark.slow
def test_default_manoeuvre_by_both_paths():
    """Done-when: the default 28 s manoeuvre gives the same gear sequence, events and times by both
    paths (rules of :func:`check_same_run`)."""
    out = by_both_paths(28.0)
    check_same_run(out["compiled"], out["reference"], ["1", "2", "3", "4", "3", "2", "1"], 6, end_stop_tol=0.06)


def test_energy_balance_at_25_6_khz_output():
    """Done-when: energy balance error < 0.01 % with output at 25.6 kHz over the whole run; the
    samples at 25.6 kHz fill the whole run."""
    out = S.run_variant(dict(cfg=cfg(solver={"sample_ms": 1 / 25.6})))
    assert out["energy_error"] < 0.01
    assert out["t"].size == 28 * 25600 + 1
    assert np.allclose(np.diff(out["t"]), 1 / 25600)


def test_output_windows_sample_the_same_trajectory():
    """The output rate never changes the integration (samples are dense-output evaluations): a run
    with 25.6 kHz windows equals the plain run at every shared 2 ms sample, to rounding."""
    base = S.run_variant(dict(cfg=cfg(manoeuvre={"t_end": 5.0})))
    win = S.run_variant(dict(cfg=cfg(manoeuvre={"t_end": 5.0}, solver={"sample_ms": 1 / 25.6},
                                     output={"windows": [[3.0, 3.2], [4.0, 4.6]], "outside_sample_ms": 2.0})))
    inside = (win["t"] >= 3.0) & (win["t"] <= 3.2)
    assert np.allclose(np.diff(win["t"][inside]), 1 / 25600)
    assert np.all(win["window"][inside] == 0) and np.all(win["window"][win["t"] < 2.9] == -1)
    common, ia, ib = np.intersect1d(np.round(base["t"], 9), np.round(win["t"], 9), return_indices=True)
    assert common.size > 2000
    np.testing.assert_allclose(win["speed"][:, ib], base["speed"][:, ia], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(win["bearing_force"][..., ib], base["bearing_force"][..., ia], rtol=1e-9, atol=1e-6)


def test_variants_of_inertia():
    """[variants] of the 2nd idle gear's inertia: one Dataset with a variant dimension; a heavier gear
    takes longer to synchronise (the cone torque is the same, Eq. 3.4: t = J_eff dw / T_s)."""
    from drivetrain.variants import expand

    d = copy.deepcopy(BASE)
    d["manoeuvre"] = {**d.get("manoeuvre", {}), "t_end": 3.5}
    d["variants"] = {"light": {"scale": {"layout.gears.2.inertia": 0.93}}, "nominal": {},
                     "heavy": {"scale": {"layout.gears.2.inertia": 1.07}}}
    named = expand(DCTStudy, d)
    ds = S.run_dct_variants(named, Runner(workers=2, progress=False))
    assert list(ds.variant.values) == ["light", "nominal", "heavy"]
    durations = []
    for v in ds.variant.values:
        dv = ds.sel(variant=v)
        names, times = dv.event_name.values, dv.event_time.values
        t_contact = next(t for n, t in zip(names, times) if n == "ring_contact")
        t_sync = next(t for n, t in zip(names, times) if n == "synchronised")
        durations.append(t_sync - t_contact)
    assert durations[0] < durations[1] < durations[2]
    # each variant's own config is kept: the inertia that reached its model
    g2 = [json.loads(str(x))["layout"]["gears"]["2"]["inertia"] for x in ds.variant_inputs.values]
    assert g2[0] == pytest.approx(0.93 * g2[1]) and g2[2] == pytest.approx(1.07 * g2[1])
    s = S.summary_dct(ds)
    assert set(s["variants"]) == set(ds.variant.values)
    # a variant that changes the time grid is refused before anything runs
    d["variants"]["long"] = {"set": {"manoeuvre.t_end": 4.0}}
    with pytest.raises(InputError, match="time grid") as exc:
        S.run_dct_variants(expand(DCTStudy, d), Runner(workers=1, progress=False))
    assert exc.value.field == "variants.long"
