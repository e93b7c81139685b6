"""The independent 2-link closed form (paper eq. 51, G11 corrected), test paths, and two small
helpers of the tests (the command line in-process, a shipped scenario with changes).

Never used by the package: it is the check Pinocchio is compared with."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
TWO_LINK = ROOT / "urdf" / "two_link.urdf"



def cli(args, capsys):
    """blf_pin.cli.main(args) in this process: (exit code, stdout, stderr)."""
    from blf_pin.cli import main

    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def shipped(name: str = "paper_case2", **changes):
    """A shipped scenario with changes, `group__key=value` for one level down ("controller__K2")."""
    from blf_pin.scenario import read_yaml, scenario_from_dict

    data = read_yaml(SCENARIOS / f"{name}.yaml")
    for key, value in changes.items():
        *parents, last = key.split("__")
        target = data
        for part in parents:
            target = target[part]
        target[last] = value
    return scenario_from_dict(data, base_dir=SCENARIOS)


# The paper's arm (DESIGN.md section 3).
M1, M2, L1, L2, GRAV = 2.0, 0.85, 0.35, 0.31, 9.81
R1, R2 = L1 / 2, L2 / 2
I1, I2 = M1 * L1**2 / 4, M2 * L2**2 / 4


def closed_form_M(q):
    c2 = np.cos(q[1])
    m11 = M1 * R1**2 + M2 * (L1**2 + R2**2 + 2 * L1 * R2 * c2) + I1 + I2
    m12 = M2 * (R2**2 + L1 * R2 * c2) + I2
    m22 = M2 * R2**2 + I2
    return np.array([[m11, m12], [m12, m22]])


def closed_form_C(q, dq):
    hs = M2 * L1 * R2 * np.sin(q[1])
    return np.array([[-hs * dq[1], -hs * (dq[0] + dq[1])], [hs * dq[0], 0.0]])


def closed_form_G(q):
    """Eq. 51 with the misprint fixed: (m1 r1 + m2 l1) g cos q1, not (m1 r2 + m2 l1)."""
    c12 = np.cos(q[0] + q[1])
    return np.array([(M1 * R1 + M2 * L1) * GRAV * np.cos(q[0]) + M2 * R2 * GRAV * c12, M2 * R2 * GRAV * c12])




def closed_form_terms(q, dq, *, m2=M2, i2=I2, payload_mass=0.0, payload_at=0.0, payload_inertia=0.0):
    """M, C q' + G of the 2-link arm with link 2's mass m2 [kg] and inertia i2 [kg m^2] (about
    its centre at R2, the joint axis) changed, plus a payload of mass payload_mass at
    payload_at [m] along link 2 with its own payload_inertia about its centre.

    Link 2 and the payload are one rigid body: mass m, centre r, inertia I about r
    (parallel-axis theorem), entered into eq. 51 in place of (m2, r2, I2)."""
    m = m2 + payload_mass
    r = (m2 * R2 + payload_mass * payload_at) / m
    inertia = i2 + m2 * (R2 - r) ** 2 + payload_inertia + payload_mass * (payload_at - r) ** 2
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = M1 * R1**2 + m * (L1**2 + r**2 + 2 * L1 * r * c2) + I1 + inertia
    m12 = m * (r**2 + L1 * r * c2) + inertia
    m22 = m * r**2 + inertia
    hs = m * L1 * r * s2
    C = np.array([[-hs * dq[1], -hs * (dq[0] + dq[1])], [hs * dq[0], 0.0]])
    c12 = np.cos(q[0] + q[1])
    G = np.array([(M1 * R1 + m * L1) * GRAV * np.cos(q[0]) + m * r * GRAV * c12, m * r * GRAV * c12])
    return np.array([[m11, m12], [m12, m22]]), C @ dq + G
