"""Calibration files: mapping round trips and every validation error names file and joint."""

from __future__ import annotations

import json

import numpy as np
import pytest

from artimo.hw_bridge import CalibrationError, example_calibration_path, load_calibration, save_calibration
from artimo.hw_bridge.calibration import SERVO_MAX_RAD

OP3 = [
    "r_sho_pitch",
    "l_sho_pitch",
    "r_sho_roll",
    "l_sho_roll",
    "r_el",
    "l_el",
    "r_hip_yaw",
    "l_hip_yaw",
    "r_hip_roll",
    "l_hip_roll",
    "r_hip_pitch",
    "l_hip_pitch",
    "r_knee",
    "l_knee",
    "r_ank_pitch",
    "l_ank_pitch",
    "r_ank_roll",
    "l_ank_roll",
    "head_pan",
    "head_tilt",
]


def joint(name="a", id=1, sign=1, zero_offset=0.0, min=-1.0, max=1.0, **extra):
    return {"name": name, "id": id, "sign": sign, "zero_offset": zero_offset, "min": min, "max": max, **extra}


def write(tmp_path, joints, **top):
    path = tmp_path / "cal.json"
    path.write_text(json.dumps({"version": 1, "joints": joints, **top}))
    return path


def test_packaged_op3_example_names_the_op3_joints_in_id_order():
    cal = load_calibration(example_calibration_path(), required_joints=OP3)
    assert cal.names == tuple(OP3)
    assert cal.ids == tuple(range(1, 21))


def test_joint_servo_mapping_round_trips_with_sign_and_offset(tmp_path):
    cal = load_calibration(write(tmp_path, [joint("a", 1, -1, 0.2), joint("b", 2, 1, -0.3)]))
    q = np.array([0.5, -0.25])
    np.testing.assert_allclose(cal.joint_to_servo(q), [-0.5 + 0.2, -0.25 - 0.3])
    np.testing.assert_allclose(cal.servo_to_joint(cal.joint_to_servo(q)), q)
    lo, hi = cal.servo_limits()
    np.testing.assert_allclose(lo, [-0.8, -1.3])
    np.testing.assert_allclose(hi, [1.2, 0.7])


def test_save_and_load_round_trip(tmp_path):
    cal = load_calibration(example_calibration_path())
    save_calibration(tmp_path / "x.json", cal)
    assert load_calibration(tmp_path / "x.json").joints == cal.joints


@pytest.mark.parametrize(
    "joints, top, message, joint_name",
    [
        ([joint("a", 1), joint("b", 1)], {}, "duplicate servo ID 1", "b"),
        ([joint("a", 1), joint("a", 2)], {}, "listed twice", "a"),
        ([joint("a", 1, max=3.5)], {}, "outside the servo's range", "a"),
        ([joint("a", 1, zero_offset=2.5, max=1.0)], {}, "outside the servo's range", "a"),
        ([joint("a", 1, gain=3)], {}, "unknown keys ['gain']", "a"),
        ([{"name": "a", "id": 1, "sign": 1}], {}, "missing keys ['max', 'min', 'zero_offset']", "a"),
        ([joint("a", 1, sign=2)], {}, "sign must be 1 or -1", "a"),
        ([joint("a", 1, min=1.0, max=0.5)], {}, "min < max", "a"),
        ([joint("a", 1.5)], {}, "id must be an integer", "a"),
        ([joint("a", 300)], {}, "0..252", "a"),
        ([joint("a", 1, min="x")], {}, "min must be a number", "a"),
        ([joint("a", 1)], {"offsets": 1}, "unknown keys ['offsets']", None),
    ],
)
def test_invalid_files_give_clear_errors(tmp_path, joints, top, message, joint_name):
    path = write(tmp_path, joints, **top)
    with pytest.raises(CalibrationError) as err:
        load_calibration(path)
    assert message in str(err.value) and str(path) in str(err.value)
    assert err.value.joint == joint_name


def test_missing_joints_are_listed(tmp_path):
    path = write(tmp_path, [joint("a", 1)])
    with pytest.raises(CalibrationError, match=r"missing joints \['b', 'c'\]"):
        load_calibration(path, required_joints=["a", "b", "c"])


def test_unreadable_files(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"joints": [\n  {"name": }]}')
    with pytest.raises(CalibrationError, match=r"bad.json:2: not valid JSON"):
        load_calibration(bad)


def test_limit_at_the_servo_range_edge_is_accepted(tmp_path):
    cal = load_calibration(write(tmp_path, [joint("a", 1, min=-np.pi, max=SERVO_MAX_RAD)]))
    assert cal.upper[0] == SERVO_MAX_RAD


def test_index_for_maps_target_names_to_servo_order(tmp_path):
    cal = load_calibration(write(tmp_path, [joint("a", 1), joint("b", 2)]))
    np.testing.assert_array_equal(cal.index_for(["x", "b", "a"]), [2, 1])
    with pytest.raises(CalibrationError, match=r"lack calibrated joints \['b'\]"):
        cal.index_for(["a"])


def test_hw_bridge_imports_neither_the_sdk_nor_the_simulation():
    import subprocess
    import sys

    code = (
        "import sys, artimo.hw_bridge, artimo.cli.servo; "
        "bad = [m for m in sys.modules if m.startswith(('dynamixel_sdk', 'artimo.retarget', 'artimo.sim', "
        "'mujoco', 'torch'))]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
