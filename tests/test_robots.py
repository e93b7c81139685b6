"""Any robot: example-robot-data arms, a user's URDF with package:// meshes, locked joints,
continuous joints, joint names, bounds from URDF limits, and the errors of n-joint input."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS

from blf_pin import load_scenario, run
from blf_pin.cli import main
from blf_pin.exceptions import ModelError
from blf_pin.model import example_urdf, load_robot
from blf_pin.scenario import sampled_data_ratio, scenario_from_dict
from blf_pin.urdf import read_urdf


@pytest.mark.parametrize("name,n", [("panda_tracking", 7), ("ur5_tracking", 6), ("planar3_meshes", 3)])
def test_shipped_robot_scenarios_hold_their_bounds(name, n):
    s = load_scenario(SCENARIOS / f"{name}.yaml")
    assert s.n == n and not s.warnings
    r = run(s)
    assert r.completed and r.constraint_satisfied
    assert np.max(r.e1_over_kq) < 1.0
    m = r.metrics()
    assert all(j["max_abs_tau_over_effort"] is not None for j in m["joints"])
    late = r.t >= r.t[-1] - 2.0
    assert np.max(np.abs(r.e1[late])) < 0.2 * np.max(np.abs(r.e1[0])) + 1e-3


def test_panda_names_and_effort_ratio():
    s = load_scenario(SCENARIOS / "panda_tracking.yaml")
    assert s.joint_names[0] == "panda_joint1" and len(s.joint_names) == 7
    assert s.K2[6] == 2.5  # given by joint name
    r = run(s)
    m = r.metrics()
    for j, joint in zip(m["joints"], s.robot.joints):
        assert j["max_abs_tau_over_effort"] == pytest.approx(j["max_abs_tau"] / joint.effort)
    assert max(j["max_abs_tau_over_effort"] for j in m["joints"]) < 1.0  # within the Panda's torque limits


def test_package_dirs_resolve_meshes():
    s = load_scenario(SCENARIOS / "planar3_meshes.yaml")
    paths = [g.meshPath for g in s.robot.visual_model.geometryObjects]
    assert len(paths) == 3 and all(p.endswith(".stl") and (ROOT / "urdf" / "packages") .as_posix() in p for p in paths)


def _generic(robot: dict, duration: float = 2.0) -> dict:
    """scenarios/any_arm.yaml with another robot: what a user does to try their arm."""
    data = yaml.safe_load((SCENARIOS / "any_arm.yaml").read_text())
    data["robot"] = robot
    data["duration"] = duration
    return data


@pytest.mark.parametrize("example", ["z1", "xarm7", "so101", "ur10", "icub_reduced", "allegro_left_hand"])
def test_other_example_robots_run_from_one_recipe(example):
    s = scenario_from_dict(_generic({"example": example}), file=f"<{example}>")
    # K2 = w / diag(M0^-1): every diagonal entry of dt M0^-1 K2 is dt w = 0.15
    Minv = np.linalg.inv(s.robot.mass_matrix(s.q0))
    np.testing.assert_allclose(np.diag(s.dt * Minv * s.K2[None, :]), 0.15, rtol=1e-12)
    assert sampled_data_ratio(s.robot, s.q0, s.K2, s.dt)[0] < 1.5
    r = run(s)
    assert r.completed and r.constraint_satisfied, r.failure


def _mimic(example: str) -> list[str]:
    return sorted(read_urdf(*example_urdf(example)).mimic)


@pytest.mark.parametrize("example, locked, warned", [
    # pr2: two head links with moments (0.001, 0.001, 0.01), positive definite but no rigid body's;
    # its 10 mimic finger joints, the torso (0.31 m of travel, under 2 (margin + X1)) and the
    # continuous roll joints (no URDF limits for from_urdf) locked
    ("pr2", ["torso_lift_joint", "l_forearm_roll_joint", "l_wrist_roll_joint", "r_forearm_roll_joint",
             "r_wrist_roll_joint"], "'sensor_mount_link' (0.001, 0.001, 0.01)"),
    # tiago: the antennas' tensors are indefinite (moments -3.5e-8, 3.5e-8, 9.1e-8), welded to the base
    ("tiago_no_hand", ["wheel_left_joint", "wheel_right_joint", "torso_lift_joint"],
     "'base_antenna_left_link' (-3.53486e-08, 3.50085e-08, 9.08701e-08)"),
])
def test_example_robots_with_impossible_inertias_run_with_a_warning(example, locked, warned):
    s = scenario_from_dict(_generic({"example": example, "locked_joints": _mimic(example) + locked}),
                           file=f"<{example}>")
    (warning,) = [w for w in s.warnings if warned in w]
    assert ("the dynamics are those of the tensor as written" if example == "pr2" else "the dynamics ignore it") \
        in warning
    assert np.linalg.eigvalsh(s.robot.mass_matrix(s.q0))[0] > 0
    r = run(s)
    assert r.completed and r.constraint_satisfied, r.failure


def test_icub_loads_once_its_point_mass_head_has_no_joint_of_its_own():
    # icub's head: 1.34 kg, inertia tensor 0 but for ixz = 2.4e-35 (rounding noise, accepted); a point mass
    # on neck_yaw's axis, so neck_yaw moves nothing and M0 is singular: a legitimate refusal, until it is locked
    with pytest.raises(ModelError, match="M0 is not positive definite.*joint 'neck_yaw' moves no mass"):
        load_robot(example="icub")
    robot = load_robot(example="icub", locked_joints=["neck_yaw"])
    assert robot.n == 31 and not robot.warnings
    assert load_robot(example="tiago").n == 48  # the whole tiago (wheels, casters, hand) loads too


def test_continuous_joints_are_revolute_without_limits():
    robot = load_robot(example="double_pendulum_continuous")
    assert robot.n == 2 and robot.model.nq == 2
    assert all(j.lower == -np.inf and j.upper == np.inf for j in robot.joints)
    with pytest.raises(Exception, match="no finite URDF limits"):
        scenario_from_dict(_generic({"example": "double_pendulum_continuous"}), file="<dp>")


def test_locked_joint_values_by_map():
    robot = load_robot(example="panda", locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02})
    assert robot.n == 7


def test_gravity_override_changes_G():
    up = load_robot(urdf=ROOT / "urdf" / "two_link.urdf")
    side = load_robot(urdf=ROOT / "urdf" / "two_link.urdf", gravity=[0.0, 0.0, 0.0])
    q = np.array([0.2, 0.1])
    assert np.linalg.norm(up.gravity_torque(q)) > 1.0
    np.testing.assert_allclose(side.gravity_torque(q), 0.0, atol=1e-12)


# ------------------------------------------------------------------ bad input, n joints
def _panda(**changes) -> dict:
    data = yaml.safe_load((SCENARIOS / "panda_tracking.yaml").read_text())
    for key, value in changes.items():
        target = data
        *parents, last = key.split(".")
        for p in parents:
            target = target[p]
        target[last] = value
    return data


FLOATING = """<?xml version="1.0"?>
<robot name="floaty">
  <link name="world"/>
  <link name="body"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="float_joint" type="floating"><parent link="world"/><child link="body"/></joint>
  <joint name="elbow" type="revolute"><parent link="body"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""

BAD = {
    "unknown_joint_name": (_panda(**{"controller.K2": {"panda_joint8": 1.0}}),
                           "joints are: panda_joint1, panda_joint2"),
    "misspelt_joint_name": (_panda(**{"controller.K2": {"panda_jiont1": 1.0}}), "did you mean 'panda_joint1'"),
    "locked_joint_missing": (_panda(**{"robot.locked_joints": ["panda_finger_joint3"]}),
                             "locked joint 'panda_finger_joint3' does not exist"),
    "unknown_example": (_panda(**{"robot.example": "pandaa"}), "did you mean 'panda'"),
    "reference_leaves_limits": (_panda(**{"constraint.center": 0.0}), "outside its URDF limits"),
    "wrong_length_7": (_panda(**{"initial.q": [0.0] * 6}), "expected 7 values"),
    "fingers_not_locked": (_panda(**{"robot.locked_joints": []}), "joint 'panda_finger_joint2' mimics joint 'panda_finger_joint1'"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_n_joint_input_exits_2(tmp_path, capsys, case):
    data, needle = BAD[case]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    code = main(["check", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err


def test_floating_joint_is_a_clean_error_unless_locked(tmp_path, capsys):
    urdf = tmp_path / "floaty.urdf"
    urdf.write_text(FLOATING)
    data = {"robot": {"urdf": "floaty.urdf"}, "initial": {}, "reference": {"amplitude": 0.1, "frequency": 1.0},
            "constraint": {"k_c": 0.5}, "controller": {"k1": 1.0, "K2": 5.0}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "joint 'float_joint' is floating" in err and "lock it" in err
    data["robot"]["locked_joints"] = ["float_joint"]
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 0


@pytest.mark.parametrize("text,needle", [
    ("<robot name='x'><link name='a'/>", "malformed XML"),
    ("<robt name='x'/>", "needs <robot>"),
    ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
     "<child link='c'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>", "link 'c', which does not exist"),
    ("<robot name='x'><link name='a'/><link name='b'/></robot>", "2 trees"),
])
def test_broken_urdf_files_get_one_line(tmp_path, capsys, text, needle):
    (tmp_path / "arm.urdf").write_text(text)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"robot": {"urdf": "arm.urdf"}, "initial": {}, "reference": {},
                                    "controller": {"k1": 1.0, "K2": 5.0}}))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "robot.urdf" in err, err


def test_missing_mesh_is_a_warning_not_an_error(tmp_path, capsys):
    text = (ROOT / "urdf" / "planar3.urdf").read_text()
    (tmp_path / "arm.urdf").write_text(text)
    path = tmp_path / "s.yaml"
    data = yaml.safe_load((SCENARIOS / "planar3_meshes.yaml").read_text())
    data["robot"] = {"urdf": "arm.urdf"}  # no package_dirs: the meshes cannot be found
    data["duration"] = 0.1
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 0
    err = capsys.readouterr().err
    assert "3 mesh file(s) not found" in err and "package://planar3_description/meshes/link1.stl" in err
    s = load_scenario(path)
    assert s.robot.visual_model is None


def test_bounds_from_urdf_limits_about_a_hand_set_centre():
    # planar3's limits are [-2.5, 2.5]: about c = 0, k_c = 2.5 - margin; about c = 1.0 the
    # nearer limit is 1.5 away, so k_c = 1.5 - margin and c + k_c stays inside the range.
    data = yaml.safe_load((SCENARIOS / "planar3_meshes.yaml").read_text())
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    np.testing.assert_allclose(s.bound.k_c.offset, 2.5 - 0.5)
    data["constraint"]["center"] = [1.0, 0.0, -1.0]
    data["constraint"]["X1"] = [0.6, 1.0, 0.6]
    data["initial"] = {}
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    np.testing.assert_allclose(s.bound.k_c.offset, [1.0, 2.0, 1.0])
    assert np.all(s.bound.center + s.bound.k_c.offset <= 2.5) and np.all(s.bound.center - s.bound.k_c.offset >= -2.5)
