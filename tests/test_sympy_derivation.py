"""The kernel's equations of motion against a symbolic Lagrangian derivation.

The reference is built here from first principles, independently of ``rip_env.dynamics``:
positions of the arm, the pendulum base link and the sliding extension in 3-D, the rotation
matrix of the pendulum, slender-body inertia tensors (zero inertia about the long axis),
gravity, and the joint frictions as generalized forces. The extension's distance d(t) is a
prescribed function of time, so the Euler-Lagrange equations carry ḋ and d̈ terms. Everything
is divided by kτ at the end (current units).

Frame: e_r along the arm (the pendulum's pivot axis), e_t the arm's direction of travel, e_z
up. The pendulum's long axis is u = -sin θ2 e_t + cos θ2 e_z, so θ2 = 0 is upright and the
inertia coupling is M12 = -σ3·R·cos θ2 as documented in ``rip_env.dynamics``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from rip_env.dynamics import accelerations
from rip_env.params import PlantParams, kernel_coefficients

t = sp.symbols("t", real=True)
# Physical parameters (SI): arm inertia about the motor axis without the pendulum, pivot
# radius R = l1/2, base link mass/CoM/inertia, extension mass/CoM at d = 0/inertia, gravity,
# torque constant and the three friction coefficients.
Ia, R, mb, ab, Ib, me, ae, Ie, g, kt, b1, b2, d1 = sp.symbols(
    "I_a R m_b a_b I_b m_e a_e I_e g k_tau b_1 b_2 d_1", positive=True
)
PARAM_SYMBOLS = (Ia, R, mb, ab, Ib, me, ae, Ie, g, kt, b1, b2, d1)
# Plain symbols that replace the time functions after differentiation.
th1s, th2s, w1s, w2s, a1s, a2s = sp.symbols("theta1 theta2 w1 w2 alpha1 alpha2", real=True)
ds, vs, accs, cur = sp.symbols("d v acc i", real=True)


def _frame(th1: sp.Expr, th2: sp.Expr) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix, sp.Matrix]:
    """Unit vectors e_r, e_t of the arm, the pendulum's long axis u, and the pendulum's
    rotation matrix (columns: pivot axis e_r, w = u × e_r, long axis u; right-handed)."""
    e_r = sp.Matrix([sp.cos(th1), sp.sin(th1), 0])
    e_t = sp.Matrix([-sp.sin(th1), sp.cos(th1), 0])
    e_z = sp.Matrix([0, 0, 1])
    u = -sp.sin(th2) * e_t + sp.cos(th2) * e_z
    w = u.cross(e_r)
    rot = sp.Matrix.hstack(e_r, w, u)
    return e_r, e_t, u, rot


def _energies(th1: sp.Expr, th2: sp.Expr, d: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """T and V of arm + base link + extension [J], with all coordinates functions of t."""
    e_r, _, u, rot = _frame(th1, th2)
    p_base = R * e_r + ab * u
    p_ext = R * e_r + (ae + d) * u
    v_base = p_base.diff(t)
    v_ext = p_ext.diff(t)
    # Body-frame angular velocity from the rotation matrix: skew(ω_body) = Rotᵀ·dRot/dt.
    omega_skew = rot.T * rot.diff(t)
    omega_body = sp.Matrix([omega_skew[2, 1], omega_skew[0, 2], omega_skew[1, 0]])
    # Slender bodies: equal inertia about the two axes normal to u, none about u (body axis 3).
    def rot_energy(inertia: sp.Symbol) -> sp.Expr:
        return sp.Rational(1, 2) * inertia * (omega_body[0] ** 2 + omega_body[1] ** 2)

    kinetic = (
        sp.Rational(1, 2) * Ia * th1.diff(t) ** 2
        + sp.Rational(1, 2) * mb * v_base.dot(v_base)
        + sp.Rational(1, 2) * me * v_ext.dot(v_ext)
        + rot_energy(Ib)
        + rot_energy(Ie)
    )
    potential = g * (mb * p_base[2] + me * p_ext[2])
    return kinetic, potential


def _to_symbols(expr: sp.Expr, funcs: dict[str, sp.Function]) -> sp.Expr:
    """Replace θ1(t), θ2(t), d(t) and their derivatives by plain symbols (highest order first)."""
    th1, th2, d = funcs["th1"], funcs["th2"], funcs["d"]
    rep = [
        (th1.diff(t, 2), a1s), (th2.diff(t, 2), a2s), (d.diff(t, 2), accs),
        (th1.diff(t), w1s), (th2.diff(t), w2s), (d.diff(t), vs),
        (th1, th1s), (th2, th2s), (d, ds),
    ]
    for old, new in rep:
        expr = expr.subs(old, new)
    return expr


@functools.lru_cache(maxsize=1)
def derivation() -> dict[str, object]:
    """Euler-Lagrange residuals in current units, split into M·θ̈ + rest = 0 form.

    Returns a dict with ``M`` (2×2 sympy matrix), ``rest`` (2-vector, the residual at θ̈ = 0,
    input and friction included), ``Qd`` (the force the drive must supply along the extension,
    divided by kτ) and ``T``/``V`` (energies divided by kτ) in plain symbols.
    """
    th1 = sp.Function("th1", real=True)(t)
    th2 = sp.Function("th2", real=True)(t)
    d = sp.Function("d", real=True)(t)
    funcs = {"th1": th1, "th2": th2, "d": d}
    kinetic, potential = _energies(th1, th2, d)
    lag = kinetic - potential
    # Generalized (non-conservative) forces: motor torque kτ·i and friction on θ1, viscous on θ2.
    q_gen = [kt * cur - b1 * th1.diff(t) - d1 * sp.sign(th1.diff(t)), -b2 * th2.diff(t)]
    residuals = []
    for q, qf in zip((th1, th2), q_gen):
        el = lag.diff(q.diff(t)).diff(t) - lag.diff(q) - qf
        residuals.append(sp.expand(_to_symbols(el, funcs) / kt))
    mass = sp.Matrix(2, 2, lambda r, k: sp.diff(residuals[r], (a1s, a2s)[k]))
    rest = sp.Matrix([res.subs({a1s: 0, a2s: 0}) for res in residuals])
    # d treated as a coordinate: the force along it that realizes the prescribed d(t).
    q_d = sp.expand(_to_symbols(lag.diff(d.diff(t)).diff(t) - lag.diff(d), funcs) / kt)
    return {
        "M": mass,
        "rest": rest,
        "Qd": q_d,
        "T": sp.expand(_to_symbols(kinetic, funcs) / kt),
        "V": sp.expand(_to_symbols(potential, funcs) / kt),
    }


STATE_SYMBOLS = (th1s, th2s, w1s, w2s, cur, ds, vs, accs)


@functools.lru_cache(maxsize=1)
def numeric_model():
    """lambdify'd M and rest as functions of (*STATE_SYMBOLS, *PARAM_SYMBOLS)."""
    der = derivation()
    args = (*STATE_SYMBOLS, *PARAM_SYMBOLS)
    m_fn = sp.lambdify(args, der["M"], modules="numpy")
    r_fn = sp.lambdify(args, der["rest"], modules="numpy")
    return m_fn, r_fn


def _random_params(rng: np.random.Generator) -> PlantParams:
    return PlantParams(
        torque_constant=rng.uniform(0.05, 2.0),
        arm_length=rng.uniform(0.1, 1.0),
        arm_inertia=rng.uniform(1e-3, 0.2),
        base_mass=rng.uniform(0.02, 1.0),
        base_com=rng.uniform(0.0, 0.5),
        base_inertia=rng.uniform(0.0, 1e-2),
        extension_mass=rng.uniform(0.02, 1.0),
        extension_com=rng.uniform(0.0, 0.5),
        extension_inertia=rng.uniform(0.0, 1e-2),
        stroke=1.0,
        arm_viscous=rng.uniform(0.0, 0.1),
        pendulum_viscous=rng.uniform(0.0, 0.05),
        arm_coulomb=rng.uniform(0.0, 0.2),
        gravity=rng.uniform(1.0, 20.0),
    )


def _param_values(p: PlantParams) -> tuple[float, ...]:
    return (
        p.arm_inertia, 0.5 * p.arm_length, p.base_mass, p.base_com, p.base_inertia,
        p.extension_mass, p.extension_com, p.extension_inertia, p.gravity, p.torque_constant,
        p.arm_viscous, p.pendulum_viscous, p.arm_coulomb,
    )


def test_theta1_drops_out_of_the_lagrangian_equations() -> None:
    """Rotational symmetry about the motor axis: θ1 must not appear once trig-simplified."""
    der = derivation()
    for expr in (*der["M"], *der["rest"], der["Qd"]):
        assert th1s not in sp.trigsimp(expr).free_symbols


def test_kernel_matches_symbolic_accelerations_at_random_states() -> None:
    """θ̈ of the compiled kernel equals the solution of the symbolic M θ̈ = -rest."""
    m_fn, r_fn = numeric_model()
    rng = np.random.default_rng(20260512)
    worst = 0.0
    n_params, n_states = 40, 50
    for _ in range(n_params):
        p = _random_params(rng)
        c = kernel_coefficients(p)
        pv = _param_values(p)
        for _ in range(n_states):
            th1 = rng.uniform(-np.pi, np.pi)
            th2 = rng.uniform(-np.pi, np.pi)
            w1, w2 = rng.uniform(-15.0, 15.0, size=2)
            i = rng.uniform(-10.0, 10.0)
            d = rng.uniform(0.0, 1.0)
            v = rng.uniform(-1.0, 1.0)
            a = rng.uniform(-10.0, 10.0)
            state = (th1, th2, w1, w2, i, d, v, a)
            mass = np.asarray(m_fn(*state, *pv), dtype=float)
            rest = np.asarray(r_fn(*state, *pv), dtype=float).reshape(2)
            ref = np.linalg.solve(mass, -rest)
            got = np.array(accelerations(c, th2, w1, w2, i, d, v, a))
            # Scale by the largest acceleration so that a near-zero component does not
            # make the relative error meaningless.
            err = np.max(np.abs(got - ref)) / max(np.max(np.abs(ref)), 1e-12)
            worst = max(worst, err)
    print(f"max relative error kernel vs sympy over {n_params * n_states} states: {worst:.3e}")
    assert worst < 1e-9, f"max relative error {worst:.3e}"


def test_kernel_without_extension_terms_is_detected() -> None:
    """The comparison can fail: dropping ḋ, d̈ from the reference changes θ̈ far beyond 1e-9."""
    m_fn, r_fn = numeric_model()
    p = PlantParams()
    c = kernel_coefficients(p)
    pv = _param_values(p)
    state = (0.0, 0.4, 1.0, -2.0, 1.0, 0.3, 0.2, 1.0)
    ref_moving = np.linalg.solve(m_fn(*state, *pv), -np.reshape(r_fn(*state, *pv), 2))
    got_frozen = np.array(accelerations(c, 0.4, 1.0, -2.0, 1.0, 0.3, 0.0, 0.0))
    assert np.max(np.abs(got_frozen - ref_moving)) / np.max(np.abs(ref_moving)) > 1e-2


def _sigma_symbols() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """J1, J2, r of the paper (eq. 2) for this geometry, pivot at R = l1/2, divided by kτ."""
    j1 = (Ia + (mb + me) * R**2) / kt
    j2 = (Ib + mb * ab**2 + Ie + me * (ae + ds) ** 2) / kt
    r = (mb * ab + me * (ae + ds)) / kt
    return j1, j2, r


def test_fixed_extension_reduces_to_paper_eq_1_to_3() -> None:
    """At ḋ = d̈ = 0 the symbolic equations are exactly (1)-(3) in σ-form, pivot at l1/2."""
    der = derivation()
    s1, s2, s3 = _sigma_symbols()
    s4, s5, s6 = b1 / kt, b2 / kt, d1 / kt
    l1 = 2 * R
    S, C = sp.sin(th2s), sp.cos(th2s)
    m_paper = sp.Matrix([[s1 + s2 * S**2, -s3 * l1 * C / 2], [-s3 * l1 * C / 2, s2]])
    c_paper = sp.Matrix([2 * s2 * S * C * w1s * w2s + s3 * l1 * S * w2s**2 / 2, -s2 * S * C * w1s**2])
    g_paper = sp.Matrix([0, -s3 * g * S])
    b_paper = sp.Matrix([s4 * w1s, s5 * w2s])
    d_paper = sp.Matrix([s6 * sp.sign(w1s), 0])
    tau = sp.Matrix([cur, 0])
    fixed = {vs: 0, accs: 0}
    mass = der["M"].subs(fixed)
    rest = der["rest"].subs(fixed)
    for r_ in range(2):
        for k in range(2):
            assert sp.simplify(mass[r_, k] - m_paper[r_, k]) == 0
        diff = rest[r_] - (c_paper[r_] + g_paper[r_] + b_paper[r_] + d_paper[r_] - tau[r_])
        assert sp.simplify(diff) == 0


def test_moving_extension_terms_match_documented_h() -> None:
    """The ḋ, d̈ part of the residual is the h of rip_env.dynamics' docstring."""
    der = derivation()
    _, s2, s3 = _sigma_symbols()
    s2p, s3p = sp.diff(s2, ds), sp.diff(s3, ds)
    S, C = sp.sin(th2s), sp.cos(th2s)
    h_doc = sp.Matrix(
        [s2p * vs * S**2 * w1s - 2 * s3p * R * C * vs * w2s - s3p * R * S * accs, s2p * vs * w2s]
    )
    h_sym = der["rest"] - der["rest"].subs({vs: 0, accs: 0})
    for r_ in range(2):
        assert sp.simplify(h_sym[r_] - h_doc[r_]) == 0


def test_drive_force_matches_closed_form() -> None:
    """Force along the extension (÷kτ) used by the energy balance of tests/test_dynamics.py:
    Q_d = (me/kτ)·(d̈ - R sin θ2 θ̈1 + g cos θ2 - (ae + d)(sin²θ2 θ̇1² + θ̇2²))."""
    der = derivation()
    S, C = sp.sin(th2s), sp.cos(th2s)
    closed = me / kt * (accs - R * S * a1s + g * C - (ae + ds) * (S**2 * w1s**2 + w2s**2))
    assert sp.simplify(der["Qd"] - closed) == 0


def test_energy_has_the_kernel_form() -> None:
    """T + V at ḋ = 0 is ½θ̇ᵀMθ̇ + σ3 g cos θ2 (the kernel's ``energy``), and the ḋ part of T
    is (me/kτ)(½ḋ² - R sin θ2 θ̇1 ḋ)."""
    der = derivation()
    s1, s2, s3 = _sigma_symbols()
    S, C = sp.sin(th2s), sp.cos(th2s)
    kin_fixed = sp.Rational(1, 2) * ((s1 + s2 * S**2) * w1s**2 + s2 * w2s**2) - s3 * R * C * w1s * w2s
    assert sp.simplify(der["T"].subs(vs, 0) - kin_fixed) == 0
    assert sp.simplify(der["V"] - s3 * g * C) == 0
    moving = der["T"] - der["T"].subs(vs, 0)
    assert sp.simplify(moving - me / kt * (vs**2 / 2 - R * S * w1s * vs)) == 0


@pytest.mark.parametrize("extension", [0.0, 0.35])
def test_lambdified_model_solves_like_kernel_at_default_params(extension: float) -> None:
    """A readable spot check at the default plant (Table 1 at d = 0)."""
    m_fn, r_fn = numeric_model()
    p = PlantParams()
    pv = _param_values(p)
    state = (0.3, 0.2, -1.5, 3.0, 2.5, extension, -0.15, 0.8)
    ref = np.linalg.solve(m_fn(*state, *pv), -np.reshape(r_fn(*state, *pv), 2))
    got = accelerations(kernel_coefficients(p), 0.2, -1.5, 3.0, 2.5, extension, -0.15, 0.8)
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-11)
