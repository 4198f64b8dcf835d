#!/usr/bin/env python3
"""A sailtow sail controller in Python: plays sail I in place of `sailtow-sail`.

It follows docs/ICD.md for the wire and docs/CONTROLLERS.md for the
arithmetic: it opens the plant's four iceoryx2 services under
`sailtow/<run id>/`, answers each new state (each `tick` and `flags` once)
with a `SailControl` for that tick, computed with the law of
`controller.kind` (loose: eqs 29, 32, 33; tight: eqs 35-51), and exits 0
when the plant says STOP. Like `sailtow-sail` it draws its own injected
timing faults (`[faults]` and `[noise] dropout`, from the same counter-based
streams, src/inject.rs): on a dropout or a freeze it answers nothing, on a
dropped reply it computes and sends nothing, on a delay it sleeps before
sending, at its crash tick it exits with status 5 (the first process only:
SAILTOW_SAIL_INCARNATION), and a sail in `faults.lost_notify_sails` sends
its controls without notifying the plant. It implements the controllers'
simplified model only and refuses any `controller.model` other than
"simplified" (exit 2).

Requirements: Python >= 3.11 (tomllib) and the iceoryx2 package from PyPI,
the same version as the Rust crate:

    python3 -m venv .venv && .venv/bin/pip install iceoryx2==0.10.0

Run it by hand against the plant and the other sails (here: the embedded
loose example, six sails, Python plays sail 3; every process gets the same
scenario, the same --set overrides and the same run id):

    cargo build --bins
    B=target/debug
    SETS="--set loop.mode=lockstep --set run.duration_s=600"
    $B/sailtow-plant $SETS --run-id py1 --out /tmp/py1 &
    for i in 0 1 2 4 5; do $B/sailtow-sail $SETS --run-id py1 --sail $i & done
    .venv/bin/python examples/python/sail_controller.py --run-id py1 --sail 3
    wait
    cat /tmp/py1/summary.json

In lockstep the plant waits for every sail, so the run is deterministic and
its trajectory should match `sailtow sim --set run.duration_s=600 --out DIR`.
Pass the same scenario file to every process (`--scenario FILE` here, a
positional argument for the Rust binaries); `--set KEY=VALUE` is accepted
here too for the law's keys (mission.*, sail.*, orbit.*, controller.*,
loop.connect_timeout_s, loop.peer_timeout_s) and the fault keys (faults.*,
noise.seed, noise.dropout, noise.dropout_per_sail; faults.clock_jitter_us is
the plant's and ignored here), so overrides can be mirrored.

Exit status: 0 on STOP; 2 protocol mismatch (message version, sail index,
incompatible types) or a bad scenario; 5 the injected crash; 3 no new state for
`loop.peer_timeout_s` (default 5 s: the plant is gone); 4 the plant's
services did not appear within `loop.connect_timeout_s` (default 20 s);
130 interrupted (SIGINT/SIGTERM); 1 any other iceoryx2 failure.

The arithmetic of a_s(t) and of both laws follows docs/CONTROLLERS.md step
by step (each step cites its section), so in lockstep the controls match
`sailtow-sail` to the last bit and the run's trajectory hash equals
`sailtow sim`'s (tests/integration/python.rs checks both laws).
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass

import iceoryx2 as iox2

# ---------------------------------------------------------------------------
# Messages (docs/ICD.md "Messages", src/msg/mod.rs)
# ---------------------------------------------------------------------------

WIRE_VERSION = 1
MAX_SAILS = 32
FLAG_STOP = 1
FLAG_FINAL = 2


class PlantState(ctypes.Structure):
    """`sailtow.PlantState.v1` (1592 bytes, 8-byte aligned)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("t_sim_s", ctypes.c_double),
        ("t_pub_ns", ctypes.c_uint64),
        ("deadline_ns", ctypes.c_uint64),
        ("n_sails", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("pos_m", (ctypes.c_double * 3) * MAX_SAILS),
        ("vel_m_s", (ctypes.c_double * 3) * MAX_SAILS),
    ]

    @staticmethod
    def type_name() -> str:
        return "sailtow.PlantState.v1"


class SailControl(ctypes.Structure):
    """`sailtow.SailControl.v1` (72 bytes, 8-byte aligned)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("sail", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("seq", ctypes.c_uint64),
        ("t_recv_ns", ctypes.c_uint64),
        ("t_send_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("accel_m_s2", ctypes.c_double * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "sailtow.SailControl.v1"


def check_layout() -> None:
    """The layout pinned by src/msg/mod.rs's unit tests."""
    assert ctypes.sizeof(PlantState) == 1592, ctypes.sizeof(PlantState)
    assert ctypes.alignment(PlantState) == 8
    assert PlantState.n_sails.offset == 48
    assert PlantState.pos_m.offset == 56
    assert PlantState.vel_m_s.offset == 56 + MAX_SAILS * 24
    assert ctypes.sizeof(SailControl) == 72, ctypes.sizeof(SailControl)
    assert ctypes.alignment(SailControl) == 8
    assert SailControl.compute_ns.offset == 40
    assert SailControl.accel_m_s2.offset == 48


# ---------------------------------------------------------------------------
# Scenario: the keys the laws need (docs/CONTROLLERS.md §2), with
# config/README.md's defaults (they equal config/loose.toml, the embedded
# default scenario).
# ---------------------------------------------------------------------------

DEFAULTS: dict[str, dict[str, object]] = {
    "mission": {
        "a_au": 0.92239,
        "e": 0.19104,
        "i_deg": 3.3312,
        "argp_deg": 126.365,
        "raan_deg": 204.462,
        "mass_kg": 4.7e10,
        "radius_m": 170.0,
        "f0_deg": 0.0,
    },
    "sail": {"count": 6, "mass_kg": 2500.0, "side_m": 100.0, "gamma_deg": 35.0},
    "orbit": {"rho0_m": 206.0, "z0_m": 146.0},
    # controller.model: the controllers' own model of the environment; this
    # sail implements "simplified" only (docs/CONTROLLERS.md §8).
    "controller": {"kind": "loose", "control": "sampled", "model": "simplified"},
    "controller.loose": {"lambda_z": 2e-4, "w": 1e-5, "l_m": 100.0, "rule": "index"},
    # b: a number, or "consistent" (eq 41 solved, docs/CONTROLLERS.md §2.6).
    "controller.tight": {
        "c": 0.01,
        "d": 0.03,
        "b": 0.0171,
        "k_a": 4e5,
        "k_d": 3e4,
        "p": 2.0,
        "f_eps": 1e-3,
        "phi": 1e-3,
    },
    "loop": {"connect_timeout_s": 20.0, "peer_timeout_s": 5.0},
    # The injected timing faults a sail draws for itself (src/inject.rs).
    "noise": {"seed": 1, "dropout": 0.0, "dropout_per_sail": None},
    "faults": {
        "seed": 4,
        "delay": "none",
        "delay_us": 0.0,
        "delay_max_us": 0.0,
        "delay_log_sigma": 0.5,
        "delay_sails": None,
        "drop_probability": 0.0,
        "drop_sails": None,
        "freeze_sails": None,
        "freeze_at_tick": 0,
        "freeze_ticks": 0,
        "crash_sails": None,
        "crash_at_tick": 0,
        "lost_notify_sails": None,
    },
}


class BadScenario(Exception):
    pass


def _set_path(doc: dict, key: str, value: object) -> None:
    parts = key.split(".")
    d = doc
    for p in parts[:-1]:
        d = d.setdefault(p, {})
        if not isinstance(d, dict):
            raise BadScenario(f"--set {key}: {p} is not a table")
    d[parts[-1]] = value


def _toml_value(text: str) -> object:
    """A `--set` value: TOML if it parses, else a string (as the Rust CLI)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def load_scenario(path: str | None, sets: list[str]) -> dict[str, dict[str, object]]:
    doc: dict = {}
    if path is not None:
        try:
            with open(path, "rb") as f:
                doc = tomllib.load(f)
        except OSError as e:
            raise BadScenario(f"cannot read scenario {path}: {e}") from None
        except tomllib.TOMLDecodeError as e:
            raise BadScenario(f"scenario {path} is not valid TOML: {e}") from None
    for s in sets:
        if "=" not in s:
            raise BadScenario(f"--set {s!r}: expected KEY=VALUE")
        k, v = s.split("=", 1)
        _set_path(doc, k.strip(), _toml_value(v.strip()))
    out: dict[str, dict[str, object]] = {}
    for section, keys in DEFAULTS.items():
        table: object = doc
        for p in section.split("."):
            table = table.get(p, {}) if isinstance(table, dict) else {}
        if not isinstance(table, dict):
            raise BadScenario(f"[{section}] must be a table")
        sec: dict[str, object] = {}
        for k, default in keys.items():
            v = table.get(k, default)
            if section == "controller.tight" and k == "b" and v == "consistent":
                pass
            elif isinstance(default, float):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise BadScenario(f"{section}.{k} = {v!r}: must be a finite number")
                v = float(v)
            sec[k] = v
        out[section] = sec
    ctl, tight = out["controller"], out["controller.tight"]
    if ctl["model"] != "simplified":
        raise BadScenario(
            f"controller.model = {ctl['model']!r}: this sail supports controller.model = \"simplified\" only "
            "(the simplified model of eqs 17/18 that docs/CONTROLLERS.md specifies), not the full model of eq 10"
        )
    if ctl["kind"] not in ("loose", "tight"):
        raise BadScenario(f"controller.kind = {ctl['kind']!r}: expected loose | tight")
    if out["controller.loose"]["rule"] not in ("index", "upper"):
        raise BadScenario(f"controller.loose.rule = {out['controller.loose']['rule']!r}: expected index | upper")
    if not 0.0 <= out["mission"]["e"] < 1.0:
        raise BadScenario(f"mission.e = {out['mission']['e']!r}: must be in [0, 1)")
    for k, positive in (
        ("c", False),
        ("d", False),
        ("b", False),
        ("k_a", True),
        ("k_d", True),
        ("p", True),
        ("f_eps", True),
        ("phi", False),
    ):
        v = tight[k]
        if v == "consistent":
            continue
        if (positive and not v > 0.0) or (not positive and not v >= 0.0):
            raise BadScenario(f"controller.tight.{k} = {v!r}: must be a finite number {'>' if positive else '>='} 0")
    if ctl["kind"] == "tight" and not out["orbit"]["rho0_m"] > 0.0:
        raise BadScenario(f"orbit.rho0_m = {out['orbit']['rho0_m']!r}: the tight law needs a ring of targets (> 0)")
    if tight["b"] == "consistent" and out["sail"]["count"] < 2:
        raise BadScenario("controller.tight.b = \"consistent\" needs at least 2 sails (eq 41)")
    return out


# ---------------------------------------------------------------------------
# The controllers, step by step as docs/CONTROLLERS.md specifies them (the
# section of each step is cited; "§n" below means docs/CONTROLLERS.md §n).
# Every float operation is written in the order given there, which is the
# Rust code's: Python evaluates a op b op c left to right as Rust does, and
# never fuses a multiply and an add.
# ---------------------------------------------------------------------------

# §2.1: src/model/constants.rs
G_M3_KG_S2 = 6.674e-11
MU_SUN_M3_S2 = 1.327_124_400_18e20
AU_M = 1.495_978_707e11
P0_N_M2 = 4.56e-6
TAU = 2.0 * math.pi  # std::f64::consts::TAU (doubling is exact)
RADS_PER_DEG = math.pi / 180.0  # §2.1: f64::to_radians multiplies by this

# §9: C's hypot. CPython's math.hypot is its own algorithm and differs from
# glibc's in the last bit for some arguments.
_LIBM = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
_LIBM.hypot.argtypes = [ctypes.c_double, ctypes.c_double]
_LIBM.hypot.restype = ctypes.c_double


def c_hypot(x: float, y: float) -> float:
    return _LIBM.hypot(x, y)


def to_radians(deg: float) -> float:
    return deg * RADS_PER_DEG


def rem_euclid(x: float, y: float) -> float:
    """§3.2: f64::rem_euclid for y > 0 (Python's % differs on -0.0)."""
    r = math.fmod(x, y)
    return r + abs(y) if r < 0.0 else r


def eccentric_sin_cos_from_mean(m_rad: float, e: float) -> tuple[float, float, float]:
    """§3: Kepler's equation M = E - e sin E by Newton: (E unwrapped, sin E, cos E)."""
    # §3.2: reduce M to [0, 2π).
    m = rem_euclid(m_rad, TAU)
    # §3.3: the starting value.
    if e < 0.8:
        sm, cm = math.sin(m), math.cos(m)
        ea = m + e * sm / max(1.0 - e * cm, 0.2)
    else:
        ea = math.pi
    s, c = math.sin(ea), math.cos(ea)
    # §3.4: at most 50 Newton steps.
    for _ in range(50):
        d = (ea - e * s - m) / (1.0 - e * c)
        ea -= d
        # §3.5: sin E and cos E after the step.
        if abs(d) < 1e-4:
            d2 = d * d
            sin_d = d * (1.0 - d2 / 6.0)
            one_m_cos_d = d2 * (0.5 - d2 / 24.0)
            s, c = s - (s * one_m_cos_d + c * sin_d), c - (c * one_m_cos_d - s * sin_d)
        else:
            s, c = math.sin(ea), math.cos(ea)
        # §3.6: the stopping rule.
        if abs(d) < 1e-15 * (1.0 + abs(ea)) or d * d * e < 2e-17 * (1.0 - e) * (1.0 + abs(ea)):
            break
    # §3.7: keep the winding of the input.
    return ea + (m_rad - m), s, c


def eccentric_from_true(f_rad: float, e: float) -> float:
    """§2.2: E0 from f0."""
    s, c = math.sin(f_rad / 2.0), math.cos(f_rad / 2.0)
    return 2.0 * math.atan2(math.sqrt(1.0 - e) * s, math.sqrt(1.0 + e) * c)


def mean_from_true(f_rad: float, e: float) -> float:
    """§2.2: M0 from f0."""
    ea = eccentric_from_true(f_rad, e)
    return ea - e * math.sin(ea)


@dataclass(frozen=True)
class KeplerOrbit:
    """The parts of kepler.rs KeplerOrbit that R(t) needs (§2.2, §3)."""

    a_m: float
    e: float
    m0_rad: float
    n_rad_s: float

    @staticmethod
    def from_true_anomaly(a_m: float, e: float, mu_m3_s2: float, f0_rad: float) -> KeplerOrbit:
        a3 = a_m * (a_m * a_m)  # §2.2: a_m.powi(3)
        return KeplerOrbit(a_m, e, mean_from_true(f0_rad, e), math.sqrt(mu_m3_s2 / a3))

    def mean_anomaly(self, t_s: float) -> float:
        """§3.1: M(t) = M0 + n t."""
        return self.m0_rad + self.n_rad_s * t_s

    def r_at(self, t_s: float) -> float:
        """§3.8: R(t) = a (1 - e cos E), with the cos E of §3.5."""
        e = self.e
        _, _, ce = eccentric_sin_cos_from_mean(self.mean_anomaly(t_s), e)
        den = 1.0 - e * ce
        return self.a_m * den


@dataclass(frozen=True)
class ControlModel:
    """§2.3: the controller's model of the environment (src/control/mod.rs)."""

    mu_a_m3_s2: float
    omega3_rad_s: float
    beta: float
    gamma_rad: float
    orbit: KeplerOrbit
    a_s_k_m3_s2: float

    @staticmethod
    def from_scenario(s: dict[str, dict[str, object]]) -> ControlModel:
        """§2.2 to §2.4, from the scenario's keys (sim.rs Setup::from_scenario)."""
        m, sl, orb = s["mission"], s["sail"], s["orbit"]
        a_m = m["a_au"] * AU_M
        mu_a = G_M3_KG_S2 * m["mass_kg"]
        orbit = KeplerOrbit.from_true_anomaly(a_m, m["e"], MU_SUN_M3_S2, to_radians(m["f0_deg"]))
        area = sl["side_m"] * sl["side_m"]
        beta = 2.0 * P0_N_M2 * area * AU_M * AU_M / (sl["mass_kg"] * MU_SUN_M3_S2)
        gamma = to_radians(sl["gamma_deg"])
        c = math.cos(gamma)
        a_s_k = beta * MU_SUN_M3_S2 * c * c
        # §2.4: eq 11, ω3 = √(μa / r0³), r0 = hypot(ρ0, z0), r0³ = r0 (r0 r0).
        r0 = c_hypot(orb["rho0_m"], orb["z0_m"])
        omega3 = math.sqrt(mu_a / (r0 * (r0 * r0)))
        return ControlModel(mu_a, omega3, beta, gamma, orbit, a_s_k)

    def a_s_m_s2(self, t_s: float) -> float:
        """§4: a_s(t) = (β μs cos²γ) / R(t)², one Kepler solve."""
        r = self.orbit.r_at(t_s)
        return self.a_s_k_m3_s2 / (r * r)


def norm2(x: float, y: float, z: float) -> float:
    """§1: |v|² = (x x + y y) + z z."""
    return x * x + y * y + z * z


def gravity(mu_a: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """§1: the asteroid's point-mass gravity -μa r / |r|³ = k r, k = (-μa) / (|r|² √|r|²)."""
    rsq = norm2(x, y, z)
    k = -mu_a / (rsq * math.sqrt(rsq))
    return k * x, k * y, k * z


@dataclass(frozen=True)
class Loose:
    """§5: the loose law (src/control/loose.rs)."""

    model: ControlModel
    z0_m: float
    lambda_z: float
    w: float
    l_m: float
    rule: str

    @staticmethod
    def from_scenario(s: dict[str, dict[str, object]]) -> Loose:
        lo = s["controller.loose"]
        return Loose(ControlModel.from_scenario(s), s["orbit"]["z0_m"], lo["lambda_z"], lo["w"], lo["l_m"], lo["rule"])

    def lifted(self, i: int, j: int, pos) -> int:
        """§5.2: which sail of the pair (i, j) eq 32 lifts."""
        a, b = (i, j) if i < j else (j, i)
        if self.rule == "index":
            return b
        return a if pos[a][2] > pos[b][2] else b

    def control(self, a_s: float, i: int, n: int, pos, vel) -> tuple[float, float, float]:
        """§5: eq 33 = eq 29 + eq 32, (0, 0, f_z) [m/s^2]."""
        x, y, z = pos[i][0], pos[i][1], pos[i][2]
        vz = vel[i][2]
        # §5.1: eq 29.
        gz = gravity(self.model.mu_a_m3_s2, x, y, z)[2]
        lz = self.lambda_z
        fz = -gz - a_s - 2.0 * lz * vz - lz * lz * (z - self.z0_m)
        # §5.2: eq 32, summed over j in index order; √ for the near pairs only.
        near = self.l_m * (1.0 + 1e-9)
        near2 = near * near
        f = 0.0
        for j in range(n):
            if j == i:
                continue
            d2 = norm2(x - pos[j][0], y - pos[j][1], z - pos[j][2])
            if d2 >= near2:
                continue
            d = math.sqrt(d2)
            if d < self.l_m and self.lifted(i, j, pos) == i:
                f += self.w * (self.l_m - d)
        # §5.3
        return (0.0, 0.0, fz + f)


def ring_points(n: int, rho0_m: float, z0_m: float) -> list[tuple[float, float, float]]:
    """§2.5: the targets ξk (src/design ring_points)."""
    out = []
    for k in range(n):
        phi = TAU * float(k) / float(n)
        out.append((rho0_m * math.cos(phi), rho0_m * math.sin(phi), z0_m))
    return out


@dataclass(frozen=True)
class FieldGains:
    """§6.1: the gains of the desired velocity field (src/control/tight.rs)."""

    c: float
    d: float
    b: float
    k_a: float
    k_d: float
    p: float

    def pow_p(self, w2: float) -> float:
        """§6.1: |w|^p from |w|² (§6.6: p = 2 takes no pow)."""
        return w2 if self.p == 2.0 else math.pow(w2, 0.5 * self.p)

    def field(self, targets, i: int, n: int, pos) -> list[float]:
        """§6.1: ṙd = g(r, ξ), eqs 35, 37, 39, 40."""
        rx, ry, rz = pos[i][0], pos[i][1], pos[i][2]
        g = [0.0, 0.0, 0.0]
        for xi in targets:
            u = (xi[0] - rx, xi[1] - ry, xi[2] - rz)
            de = self.d * math.exp(-norm2(*u) / self.k_d)
            for k in range(3):
                g[k] += self.c * u[k] + de * u[k]
        for j in range(n):
            if j != i:
                w = (rx - pos[j][0], ry - pos[j][1], rz - pos[j][2])
                be = self.b * math.exp(-self.pow_p(norm2(*w)) / self.k_a)
                for k in range(3):
                    g[k] += be * w[k]
        return g

    def field_rate(self, targets, i: int, n: int, pos, vel) -> list[float]:
        """§6.2: r̈d = (∂g/∂r)·ṙ, analytically."""
        rx, ry, rz = pos[i][0], pos[i][1], pos[i][2]
        vx, vy, vz = vel[i][0], vel[i][1], vel[i][2]
        a = [0.0, 0.0, 0.0]
        for xi in targets:
            u = (xi[0] - rx, xi[1] - ry, xi[2] - rz)
            du = (-vx, -vy, -vz)
            e = math.exp(-norm2(*u) / self.k_d)
            s = 2.0 * (u[0] * du[0] + u[1] * du[1] + u[2] * du[2]) / self.k_d
            de = self.d * e
            for k in range(3):
                a[k] += self.c * du[k] + de * (du[k] - s * u[k])
        for j in range(n):
            if j != i:
                w = (rx - pos[j][0], ry - pos[j][1], rz - pos[j][2])
                dw = (vx - vel[j][0], vy - vel[j][1], vz - vel[j][2])
                w2 = norm2(*w)
                e = math.exp(-self.pow_p(w2) / self.k_a)
                wdw = w[0] * dw[0] + w[1] * dw[1] + w[2] * dw[2]
                # §6.6: d|w|^p/dt = p |w|^{p-2} (w·ẇ), 2 (w·ẇ) for p = 2.
                dpow = 2.0 * wdw if self.p == 2.0 else self.p * math.pow(w2, 0.5 * self.p - 1.0) * wdw
                t = dpow / self.k_a
                be = self.b * e
                for k in range(3):
                    a[k] += be * (dw[k] - t * w[k])
        return a


def consistent_b(n: int, rho0_m: float, z0_m: float, g: FieldGains) -> float:
    """§2.6: eq 41 for the ring: b = -g0.x / g1.x at sail 0 with every sail on its target."""
    xi = ring_points(n, rho0_m, z0_m)
    g0 = FieldGains(g.c, g.d, 0.0, g.k_a, g.k_d, g.p).field(xi, 0, n, xi)
    gb1 = FieldGains(g.c, g.d, 1.0, g.k_a, g.k_d, g.p).field(xi, 0, n, xi)
    g1x = gb1[0] - g0[0]
    return -g0[0] / g1x


def sat_or_sign(sigma: float, phi: float) -> float:
    """§6.4: sat(σ/φ) clipped to [-1, 1]; with φ = 0, sign(σ) (0 at 0)."""
    if phi > 0.0:
        x = sigma / phi
        if x < -1.0:
            x = -1.0
        if x > 1.0:
            x = 1.0
        return x
    if sigma > 0.0:
        return 1.0
    if sigma < 0.0:
        return -1.0
    return 0.0


@dataclass(frozen=True)
class Tight:
    """§6: the tight law (src/control/tight.rs)."""

    model: ControlModel
    targets: list
    gains: FieldGains
    f_eps: float
    phi: float

    @staticmethod
    def from_scenario(s: dict[str, dict[str, object]]) -> Tight:
        t, orb, count = s["controller.tight"], s["orbit"], s["sail"]["count"]
        gains = FieldGains(t["c"], t["d"], 0.0, t["k_a"], t["k_d"], t["p"])
        b = consistent_b(count, orb["rho0_m"], orb["z0_m"], gains) if t["b"] == "consistent" else t["b"]
        gains = FieldGains(t["c"], t["d"], b, t["k_a"], t["k_d"], t["p"])
        targets = ring_points(count, orb["rho0_m"], orb["z0_m"])
        return Tight(ControlModel.from_scenario(s), targets, gains, t["f_eps"], t["phi"])

    def simplified_accel(self, a_s: float, i: int, pos, vel) -> tuple[float, float, float]:
        """§6.3: f_g of eqs 17/18 (src/model/dynamics.rs simplified_accel)."""
        m = self.model
        w3 = m.omega3_rad_s
        w2 = w3 * w3
        rx, ry, rz = pos[i][0], pos[i][1], pos[i][2]
        gx, gy, gz = gravity(m.mu_a_m3_s2, rx, ry, rz)
        return (
            2.0 * w3 * vel[i][1] + w2 * rx + gx,
            -2.0 * w3 * vel[i][0] + w2 * ry + gy,
            a_s + gz,
        )

    def control(self, a_s: float, i: int, n: int, pos, vel) -> tuple[float, float, float]:
        """§6.5: f_c = r̈d - f_g + f_ε sat(σ/φ), σ = ṙd - ṙ (eq 51)."""
        rd_dot = self.gains.field(self.targets, i, n, pos)
        rd_ddot = self.gains.field_rate(self.targets, i, n, pos, vel)
        fg = self.simplified_accel(a_s, i, pos, vel)
        u = [0.0, 0.0, 0.0]
        for k in range(3):
            sigma = rd_dot[k] - vel[i][k]
            u[k] = rd_ddot[k] - fg[k] + self.f_eps * sat_or_sign(sigma, self.phi)
        return (u[0], u[1], u[2])


def make_law(s: dict[str, dict[str, object]]) -> Loose | Tight:
    """§2: the law of controller.kind."""
    return Tight.from_scenario(s) if s["controller"]["kind"] == "tight" else Loose.from_scenario(s)


def controls(law: Loose | Tight, t_s: float, sails: list[int], n: int, pos, vel) -> list[tuple[float, float, float]]:
    """§4: one context (one Kepler solve) per state, then each sail's control."""
    a_s = law.model.a_s_m_s2(t_s)
    return [law.control(a_s, i, n, pos, vel) for i in sails]

# ---------------------------------------------------------------------------
# Injected timing faults (src/rng.rs, src/inject.rs): each sail draws its own
# from the same counter-based streams as the plant, so the plant knows which
# replies will not come. Integer arithmetic is modulo 2^64, as in Rust.
# ---------------------------------------------------------------------------

MASK64 = (1 << 64) - 1


def _splitmix64(x: int) -> tuple[int, int]:
    """One SplitMix64 step: (the advanced state, the output)."""
    x = (x + 0x9E37_79B9_7F4A_7C15) & MASK64
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58_476D_1CE4_E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D0_49BB_1331_11EB) & MASK64
    return x, z ^ (z >> 31)


def _rotl(x: int, k: int) -> int:
    return ((x << k) | (x >> (64 - k))) & MASK64


class Rng:
    """xoshiro256** seeded by SplitMix64 (src/rng.rs): the same bits."""

    def __init__(self, seed: int) -> None:
        x = seed & MASK64
        self.s = []
        for _ in range(4):
            x, v = _splitmix64(x)
            self.s.append(v)

    @staticmethod
    def stream(seed: int, stream: int) -> Rng:
        _, v = _splitmix64(seed ^ ((stream * 0xD1B5_4A32_D192_ED03) & MASK64))
        return Rng(v)

    def next_u64(self) -> int:
        s = self.s
        r = (_rotl((s[1] * 5) & MASK64, 7) * 9) & MASK64
        t = (s[1] << 17) & MASK64
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = _rotl(s[3], 45)
        return r

    def uniform(self) -> float:
        return (self.next_u64() >> 11) * (1.0 / (1 << 53))

    def uniform_in(self, lo: float, hi: float) -> float:
        return lo + (hi - lo) * self.uniform()

    def normal(self) -> float:
        u1 = 1.0 - self.uniform()
        u2 = self.uniform()
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(TAU * u2)


# Stream tags (src/inject.rs).
T_DROPOUT = 2
T_DELAY = 5
T_DROP = 6


def fault_stream(seed: int, tag: int, sail: int, k: int) -> Rng:
    key = ((k * 0x9E37_79B9_7F4A_7C15) & MASK64) ^ ((sail << 48) & MASK64) ^ ((tag << 56) & MASK64)
    return Rng.stream(seed, key)


ANSWER, DROPOUT, DROP_REPLY, FREEZE, CRASH = "answer", "dropout", "drop_reply", "freeze", "crash"
CRASH_EXIT_CODE = 5
DELAY_KINDS = ("none", "fixed", "uniform", "lognormal")


def _seed(section: str, key: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MASK64:
        raise BadScenario(f"{section}.{key} = {v!r}: must be an integer from 0 to 18446744073709551615")
    return v


def _tick(key: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 1_000_000_000_000:
        raise BadScenario(f"faults.{key} = {v!r}: must be an integer from 0 to 1000000000000")
    return v


def _sails(key: str, v: object) -> list[int] | None:
    if v is None:
        return None
    if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= 31 for i in v):
        raise BadScenario(f"faults.{key} = {v!r}: must be an array of integers from 0 to 31")
    return v


def _probability(key: str, v: float) -> float:
    if not 0.0 <= v <= 1.0:
        raise BadScenario(f"{key} = {v!r}: must be a finite number in [0, 1]")
    return v


@dataclass(frozen=True)
class Faults:
    """What this sail injects for itself: `Injector::sail_fault` and `crash_due`."""

    noise_seed: int
    dropout: float
    dropout_per_sail: list[float] | None
    seed: int
    delay: str
    delay_us: float
    delay_max_us: float
    delay_log_sigma: float
    delay_sails: list[int] | None
    drop_probability: float
    drop_sails: list[int] | None
    freeze_sails: list[int] | None
    freeze_at_tick: int
    freeze_ticks: int
    crash_sails: list[int] | None
    crash_at_tick: int
    lost_notify_sails: list[int] | None

    @staticmethod
    def from_scenario(s: dict[str, dict[str, object]]) -> Faults:
        nz, f = s["noise"], s["faults"]
        per = nz["dropout_per_sail"]
        if per is not None and (
            not isinstance(per, list)
            or not all(isinstance(p, (int, float)) and not isinstance(p, bool) and 0.0 <= p <= 1.0 for p in per)
        ):
            raise BadScenario(f"noise.dropout_per_sail = {per!r}: must be an array of finite numbers in [0, 1]")
        if per is not None and len(per) != s["sail"]["count"]:
            raise BadScenario(
                f"noise.dropout_per_sail has {len(per)} entries but sail.count = {s['sail']['count']}: give one per sail"
            )
        if f["delay"] not in DELAY_KINDS:
            raise BadScenario(f"faults.delay = {f['delay']!r}: must be one of: none | fixed | uniform | lognormal")
        for k in ("delay_us", "delay_max_us", "delay_log_sigma"):
            if f[k] < 0.0:
                raise BadScenario(f"faults.{k} = {f[k]!r}: must be a finite number >= 0")
        return Faults(
            noise_seed=_seed("noise", "seed", nz["seed"]),
            dropout=_probability("noise.dropout", nz["dropout"]),
            dropout_per_sail=None if per is None else [float(p) for p in per],
            seed=_seed("faults", "seed", f["seed"]),
            delay=f["delay"],
            delay_us=f["delay_us"],
            delay_max_us=f["delay_max_us"],
            delay_log_sigma=f["delay_log_sigma"],
            delay_sails=_sails("delay_sails", f["delay_sails"]),
            drop_probability=_probability("faults.drop_probability", f["drop_probability"]),
            drop_sails=_sails("drop_sails", f["drop_sails"]),
            freeze_sails=_sails("freeze_sails", f["freeze_sails"]),
            freeze_at_tick=_tick("freeze_at_tick", f["freeze_at_tick"]),
            freeze_ticks=_tick("freeze_ticks", f["freeze_ticks"]),
            crash_sails=_sails("crash_sails", f["crash_sails"]),
            crash_at_tick=_tick("crash_at_tick", f["crash_at_tick"]),
            lost_notify_sails=_sails("lost_notify_sails", f["lost_notify_sails"]),
        )

    @staticmethod
    def _listed(v: list[int] | None, i: int, default: bool) -> bool:
        return default if v is None else i in v

    def crashes(self, i: int) -> bool:
        return self._listed(self.crash_sails, i, False)

    def crash_due(self, k: int, i: int) -> bool:
        return self.crashes(i) and k >= self.crash_at_tick

    def loses_notify(self, i: int) -> bool:
        """`faults.lost_notify_sails`: sail i sends its controls without notifying the plant."""
        return self._listed(self.lost_notify_sails, i, False)

    def sail_fault(self, k: int, i: int) -> tuple[str, int]:
        """(kind, delay [ns]) for sail i at tick k, in src/inject.rs's precedence."""
        if self.crashes(i) and k == self.crash_at_tick:
            return CRASH, 0
        if (
            self.freeze_ticks > 0
            and self._listed(self.freeze_sails, i, False)
            and k >= self.freeze_at_tick
            and k - self.freeze_at_tick < self.freeze_ticks
        ):
            return FREEZE, 0
        per = self.dropout_per_sail
        p = per[i] if per is not None and i < len(per) else self.dropout
        if p > 0.0 and fault_stream(self.noise_seed, T_DROPOUT, i, k).uniform() < p:
            return DROPOUT, 0
        if (
            self.drop_probability > 0.0
            and self._listed(self.drop_sails, i, True)
            and fault_stream(self.seed, T_DROP, i, k).uniform() < self.drop_probability
        ):
            return DROP_REPLY, 0
        if self.delay == "none" or not self._listed(self.delay_sails, i, True):
            return ANSWER, 0
        g = fault_stream(self.seed, T_DELAY, i, k)
        if self.delay == "fixed":
            us = self.delay_us
        elif self.delay == "uniform":
            us = g.uniform_in(self.delay_us, self.delay_max_us)
        else:
            us = self.delay_us * math.exp(self.delay_log_sigma * g.normal())
        return ANSWER, max(int(math.floor(us * 1e3 + 0.5)), 0)


# ---------------------------------------------------------------------------
# The sail loop (src/node/sail.rs)
# ---------------------------------------------------------------------------

POLL = iox2.Duration.from_millis(10)


class SailExit(Exception):
    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def open_services(node, run_id: str, sail: int, timeout_s: float):
    st_name = f"sailtow/{run_id}/state"
    ctl_name = f"sailtow/{run_id}/control/{sail}"
    ev_name = f"sailtow/{run_id}/control"
    st, ctl, ev = (iox2.ServiceName.new(n) for n in (st_name, ctl_name, ev_name))
    t0 = monotonic_ns()
    while True:
        errors = []
        opened = []
        for what, build in (
            (st_name, lambda: node.service_builder(st).publish_subscribe(PlantState).open()),
            (f"{st_name} (event)", lambda: node.service_builder(st).event().open()),
            (ctl_name, lambda: node.service_builder(ctl).publish_subscribe(SailControl).open()),
            (f"{ev_name} (event)", lambda: node.service_builder(ev).event().open()),
        ):
            try:
                opened.append(build())
            except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
                if "IncompatibleTypes" in repr(e):
                    raise SailExit(2, f"sail {sail}: {what}: {e!r}: the plant speaks another message layout")
                errors.append(f"{what}: {e!r}")
        if not errors:
            return opened
        if monotonic_ns() - t0 > timeout_s * 1e9:
            raise SailExit(
                4, f"sail {sail}: the plant's services did not appear within {timeout_s} s ({'; '.join(errors)})"
            )
        time.sleep(0.02)


def run_sail(
    run_id: str,
    sail: int,
    law: Loose | Tight,
    faults: Faults,
    first: bool,
    connect_timeout_s: float,
    peer_timeout_s: float,
) -> int:
    cfg = iox2.config.default()  # the built-in defaults: no iceoryx2.toml is read
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(f"sailtow-pysail-{sail}-{run_id}"))
        .config(cfg)
        .create(iox2.ServiceType.Ipc)
    )
    state, state_ev, ctl, ctl_ev = open_services(node, run_id, sail, connect_timeout_s)
    sub = state.subscriber_builder().create()
    listener = state_ev.listener_builder().create()
    try:
        publisher = ctl.publisher_builder().create()
    except iox2.PublisherCreateError as e:
        raise SailExit(1, f"sail {sail}: publisher: {e!r} (is another process already playing sail {sail}?)")
    notifier = ctl_ev.notifier_builder().create()
    ws = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
    guard = ws.attach_deadline(listener, POLL)
    try:
        return sail_loop(sail, law, faults, first, peer_timeout_s, sub, listener, publisher, notifier, ws)
    finally:
        # Release the ports before the node (and its shared memory) goes.
        for o in (guard, ws, notifier, publisher, listener, sub):
            o.delete()


def sail_loop(sail, law, faults, first, peer_timeout_s, sub, listener, publisher, notifier, ws) -> int:
    """docs/CONTROLLERS.md §7: what the sail does with each state (its steps cited)."""
    last_seq = None
    # §7 step 3: the plant may republish a state (lockstep, after 100 ms
    # without progress): answer each (tick, flags) once, as sailtow-sail does.
    answered = None
    last_rx_ns = monotonic_ns()
    seq = 0
    newest = PlantState()
    while True:
        _, result = ws.wait_and_process_with_timeout(POLL)
        if result in (iox2.WaitSetRunResult.Interrupt, iox2.WaitSetRunResult.TerminationRequest):
            print(f"sail {sail}: interrupted after {seq} controls", file=sys.stderr)
            return 130
        # Drain the wakeups, then poll the subscriber whatever woke us (or
        # the deadline): a lost wakeup costs one poll period, never a stall.
        listener.try_wait()
        got = False
        while True:
            sample = sub.receive()
            if sample is None:
                break
            ctypes.memmove(ctypes.addressof(newest), sample.payload_ptr, ctypes.sizeof(PlantState))
            sample.delete()
            got = True
        now = monotonic_ns()
        # §7 step 1
        if not got or newest.seq == last_seq:
            if now - last_rx_ns > peer_timeout_s * 1e9:
                raise SailExit(3, f"sail {sail}: no new state for {peer_timeout_s} s: the plant is gone")
            continue
        last_seq = newest.seq
        last_rx_ns = now
        # §7 step 2
        if newest.version != WIRE_VERSION:
            raise SailExit(
                2,
                f"sail {sail}: the plant speaks message version {newest.version}, "
                f"this sail speaks version {WIRE_VERSION}: refusing",
            )
        if newest.flags & FLAG_STOP:
            return 0
        if answered == (newest.tick, newest.flags):
            continue
        answered = (newest.tick, newest.flags)
        # §7 step 4: the injected crash: the first process for this sail
        # exits before it answers the first applied tick >= crash_at_tick.
        applied = not newest.flags & FLAG_FINAL
        if first and applied and faults.crash_due(newest.tick, sail):
            raise SailExit(CRASH_EXIT_CODE, f"sail {sail}: injected crash at tick {newest.tick} ([faults] crash_sails)")
        # §7 step 5
        n = min(newest.n_sails, MAX_SAILS)
        if sail >= n:
            raise SailExit(2, f"sail {sail} does not exist: the plant has {n} sails")
        # §7 step 7: injected faults (never on the final state, which is not applied).
        kind, delay_ns = faults.sail_fault(newest.tick, sail) if applied else (ANSWER, 0)
        if kind in (CRASH, FREEZE, DROPOUT):
            continue
        t_recv_ns = monotonic_ns()
        # §7 step 6, then §5 or §6: the context of §4 at the state's
        # t_sim_s, then the law.
        (u,) = controls(law, newest.t_sim_s, [sail], n, newest.pos_m, newest.vel_m_s)
        if delay_ns > 0:
            time.sleep(delay_ns / 1e9)  # the injected extra compute time
        if kind == DROP_REPLY:
            continue
        # §7 step 8
        t_send_ns = monotonic_ns()
        msg = SailControl(
            version=WIRE_VERSION,
            sail=sail,
            tick=newest.tick,
            seq=seq,
            t_recv_ns=t_recv_ns,
            t_send_ns=t_send_ns,
            compute_ns=t_send_ns - t_recv_ns,
        )
        msg.accel_m_s2[0], msg.accel_m_s2[1], msg.accel_m_s2[2] = u
        seq += 1
        publisher.loan_uninit().write_payload(msg).send()
        # §7 step 8: a lost notification (`faults.lost_notify_sails`, applied
        # states only): the plant's poll has to find this control.
        if not (applied and faults.loses_notify(sail)):
            notifier.notify()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="A sailtow sail controller (loose or tight law) over iceoryx2 (docs/ICD.md, docs/CONTROLLERS.md)."
    )
    p.add_argument("--run-id", required=True, help="run id: services are under sailtow/<run id>/")
    p.add_argument("--sail", required=True, type=int, help="which sail this process plays (0-based)")
    p.add_argument("--scenario", help="scenario TOML (default: the embedded loose example, config/loose.toml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    a = p.parse_args(argv)
    check_layout()
    run_id = a.run_id
    if not (1 <= len(run_id) <= 48 and all(c.isascii() and (c.isalnum() or c in "-_") for c in run_id)):
        print(f"error: run id '{run_id}' must be 1 to 48 characters of A-Z a-z 0-9 - _", file=sys.stderr)
        return 2
    try:
        s = load_scenario(a.scenario, a.set)
    except BadScenario as e:
        print(f"sail_controller: error: {e}", file=sys.stderr)
        return 2
    count = s["sail"]["count"]
    if not 0 <= a.sail < count:
        print(f"error: --sail {a.sail}: the scenario has {count} sails (0 to {count - 1})", file=sys.stderr)
        return 2
    try:
        faults = Faults.from_scenario(s)
    except BadScenario as e:
        print(f"sail_controller: error: {e}", file=sys.stderr)
        return 2
    law = make_law(s)
    # As the Rust sail: a restarted process (incarnation > 0) does not crash again.
    try:
        first = int(os.environ.get("SAILTOW_SAIL_INCARNATION", "0")) == 0
    except ValueError:
        first = True
    try:
        return run_sail(
            run_id, a.sail, law, faults, first, s["loop"]["connect_timeout_s"], s["loop"]["peer_timeout_s"]
        )
    except SailExit as e:
        print(f"sail_controller {a.sail}: error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        return 130
    except Exception as e:  # an iceoryx2 failure: name it
        print(f"sail_controller {a.sail}: error: {type(e).__name__}: {e!r}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
