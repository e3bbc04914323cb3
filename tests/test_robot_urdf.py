"""Table 2 as a description, and the URDF writer: values, determinism, bad input."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from plant.robot import TABLE2_ARM, Link, RobotDescriptionError, SerialArm, generic_arm
from plant.urdf import write_urdf, write_urdf_file


def test_table2_values_in_si_units():
    arm = TABLE2_ARM
    assert arm.n_dof == 3
    assert [lk.mass_kg for lk in arm.links] == [33.429, 34.129, 15.612]
    assert arm.links[0].com_m == pytest.approx((0.0, 0.0, -0.07461), abs=1e-15)
    assert arm.links[1].com_m == pytest.approx((0.3477, 0.0, 0.0), abs=1e-15)
    assert arm.links[2].com_m == pytest.approx((0.3142, 0.0, 0.0), abs=1e-15)
    assert arm.links[1].inertia_kgm2 == (0.3080, 2.4655, 2.3938)
    assert arm.joints[0].origin_m == (0.0, 0.0, 0.25)
    assert arm.joints[2].origin_m == (0.7, 0.0, 0.0)
    assert arm.tool_offset_m == (0.6, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        arm.links[0].mass_kg = 1.0  # type: ignore[misc]


def test_urdf_is_deterministic_and_parses_to_the_description():
    a, b = write_urdf(TABLE2_ARM), write_urdf(TABLE2_ARM)
    assert a == b
    # a fresh interpreter gives the same bytes (no dict-order or hash-seed dependence)
    code = "from plant.robot import TABLE2_ARM; from plant.urdf import write_urdf;" \
           "import sys; sys.stdout.write(write_urdf(TABLE2_ARM))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={"PYTHONHASHSEED": "123"}).stdout
    assert out == a
    root = ET.fromstring(a)
    links = {lk.get("name"): lk for lk in root.findall("link")}
    assert set(links) == {"base_link", "link1", "link2", "link3", "ee"}
    for link in links.values():  # every link has an inertial (PyBullet gives a missing one 1 kg)
        assert link.find("inertial") is not None
    m2 = float(links["link2"].find("inertial/mass").get("value"))
    assert m2 == 34.129
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert joints["joint1"].find("axis").get("xyz") == "0 0 1.0"
    assert joints["joint2"].find("axis").get("xyz") == "0 1.0 0"
    assert joints["joint1"].find("origin").get("xyz") == "0 0 0.25"
    assert joints["ee_fixed"].get("type") == "fixed"


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(mass_kg=0.0), "mass_kg"),
        (dict(mass_kg=-3.0), "mass_kg"),
        (dict(mass_kg=float("nan")), "mass_kg"),
        (dict(inertia_kgm2=(0.1, 0.0, 0.1)), "positive definite"),
        (dict(inertia_kgm2=(0.1, -0.2, 0.1)), "positive definite"),
        (dict(inertia_kgm2=(0.1, 0.1, 5.0)), "not a physical body"),
        (dict(com_m=(0.0, float("inf"), 0.0)), "com_m"),
    ],
)
def test_bad_link_is_rejected_with_the_value_named(kwargs, fragment):
    base = dict(name="bad", mass_kg=1.0, com_m=(0, 0, 0), inertia_kgm2=(0.1, 0.1, 0.1))
    base.update(kwargs)
    with pytest.raises(RobotDescriptionError, match=fragment) as info:
        Link(**base)
    assert "bad." in str(info.value)


def test_bad_arm_structure_is_rejected():
    with pytest.raises(RobotDescriptionError, match="one link per joint"):
        SerialArm("x", joints=TABLE2_ARM.joints, links=TABLE2_ARM.links[:2])


def test_write_urdf_file_is_atomic_and_leaves_nothing_half_written(tmp_path, monkeypatch):
    target = tmp_path / "robot" / "arm3.urdf"
    write_urdf_file(TABLE2_ARM, target)
    original = target.read_bytes()
    # a failure while writing must leave the previous file intact and no temp file behind
    import plant.urdf as urdf_mod

    def boom(robot):
        raise RuntimeError("disk full")

    monkeypatch.setattr(urdf_mod, "write_urdf", boom)
    with pytest.raises(RuntimeError):
        urdf_mod.write_urdf_file(TABLE2_ARM, target)
    assert target.read_bytes() == original
    assert [p.name for p in target.parent.iterdir()] == ["arm3.urdf"]


def test_failure_during_write_removes_temp_file(tmp_path, monkeypatch):
    import os

    target = tmp_path / "arm3.urdf"
    real_replace = os.replace

    def failing_replace(src, dst):
        raise OSError("rename failed")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError):
        write_urdf_file(TABLE2_ARM, target)
    monkeypatch.setattr(os, "replace", real_replace)
    assert list(tmp_path.iterdir()) == []


def test_generic_arm_has_n_joints():
    arm = generic_arm(6)
    assert arm.n_dof == 6
    root = ET.fromstring(write_urdf(arm))
    assert len([j for j in root.findall("joint") if j.get("type") == "revolute"]) == 6
