"""Our Drake models: they parse offline, match the parameter table and the datasheet, and hold together."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from digitact.service.models import (
    PACKAGE_NAME,
    AddRobotModel,
    ConfigureParser,
    PayloadConfig,
    RobotModel,
    RobotModelConfig,
    models_dir,
)

REPO = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((models_dir() / "iiwa14_parameters.yaml").read_text())
MODEL_FILES = sorted(p for p in models_dir().iterdir() if p.suffix in (".sdf", ".urdf") or p.name.endswith(".dmd.yaml"))


def test_package_is_ours_and_named_apart_from_drakes():
    text = (models_dir() / "package.xml").read_text()
    assert re.search(r"<name>\s*digitact_models\s*</name>", text)
    parser = ConfigureParser(Parser(MultibodyPlant(0.0)))
    assert parser.package_map().Contains(PACKAGE_NAME)
    assert Path(parser.package_map().GetPath(PACKAGE_NAME)).resolve() == models_dir().resolve()


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_no_model_file_refers_to_drakes_remote_models(path):
    assert "package://drake_models" not in path.read_text()


@pytest.mark.parametrize("path", [p for p in MODEL_FILES if p.suffix == ".sdf"], ids=lambda p: p.name)
def test_every_sdf_parses_alone(path):
    plant = MultibodyPlant(0.0)
    instances = ConfigureParser(Parser(plant)).AddModels(str(path))
    assert len(instances) == 1
    assert plant.num_bodies() > 1


def test_directives_load_robot_and_pad():
    model = RobotModel()
    plant = model.plant
    assert plant.num_positions() == 7
    assert plant.HasFrameNamed("touchpad_surface")
    assert model.pad_surface_frame.body().name() == "touchpad"


def test_generated_model_files_are_up_to_date():
    result = subprocess.run(
        [sys.executable, str(REPO / "tools" / "make_model_files.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


def test_models_load_with_the_network_cut(tmp_path):
    """Parse in a process without any network (a fresh network namespace), where a remote fetch would fail."""
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot create a network namespace here (unshare --net)")
    code = "from digitact.service.models import RobotModel; print(RobotModel().plant.num_positions())"
    result = subprocess.run(
        ["unshare", "--net", sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "7"


def test_forward_kinematics_at_zero_matches_the_datasheet(model):
    plant, context = model.plant, model.create_context()
    plant.SetPositions(context, np.zeros(7))
    flange = plant.CalcRelativeTransform(context, model.world_frame, plant.GetFrameByName("iiwa_flange"))
    pad = plant.CalcRelativeTransform(context, model.world_frame, model.pad_surface_frame)
    # 0.36 base-J2 + 0.42 J2-J4 + 0.40 J4-J6 + 0.126 J6-flange.
    np.testing.assert_allclose(flange.translation(), [0, 0, 1.306], atol=1e-9)
    np.testing.assert_allclose(pad.translation(), [0, 0, 1.326], atol=1e-9)
    np.testing.assert_allclose(pad.rotation().matrix(), np.eye(3), atol=1e-9)


def test_pad_surface_rides_on_link_7_at_any_pose(model):
    plant, context = model.plant, model.create_context()
    rng = np.random.default_rng(0)
    link7 = plant.GetFrameByName("iiwa_link_7")
    for _ in range(5):
        plant.SetPositions(context, rng.uniform(model.position_lower, model.position_upper))
        X_7S = plant.CalcRelativeTransform(context, link7, model.pad_surface_frame)
        np.testing.assert_allclose(X_7S.translation(), [0, 0, 0.065], atol=1e-12)
        np.testing.assert_allclose(X_7S.rotation().matrix(), np.eye(3), atol=1e-12)


def test_masses_and_inertias_match_the_table(model):
    plant, context = model.plant, model.create_context()
    for name, link in PARAMS["links"].items():
        body = plant.GetBodyByName(name)
        inertia = body.CalcSpatialInertiaInBodyFrame(context)
        assert inertia.get_mass() == pytest.approx(link["mass"])
        np.testing.assert_allclose(inertia.get_com(), link["com"], atol=1e-12)
        about_com = inertia.Shift(inertia.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(about_com, np.diag(link["inertia_diag"]), atol=1e-12)
    table_mass = sum(link["mass"] for link in PARAMS["links"].values())
    assert plant.CalcTotalMass(context) == pytest.approx(table_mass + 0.35)


def test_joints_drives_and_limits_match_the_table():
    # The drives' rotors are in the files; the default (link-side) model leaves them out of M(q).
    plant = RobotModel(RobotModelConfig(reflected_inertia=True)).plant
    for name, joint in PARAMS["joints"].items():
        j = plant.GetJointByName(name)
        assert j.position_lower_limits()[0] == pytest.approx(joint["lower"])
        assert j.position_upper_limits()[0] == pytest.approx(joint["upper"])
        assert j.velocity_upper_limits()[0] == pytest.approx(joint["velocity"])
        actuator = plant.GetJointActuatorByName(name)
        assert actuator.effort_limit() == pytest.approx(joint["effort"])
        drive = PARAMS["drives"][name]
        assert actuator.default_rotor_inertia() == pytest.approx(drive["rotor_inertia"])
        assert actuator.default_gear_ratio() == pytest.approx(drive["gear_ratio"])


def test_reflected_inertia_is_in_the_mass_matrix_and_can_be_left_out(model):
    assert not model.config.reflected_inertia  # the default: the iiwa's link-side torque sensors
    with_rotors = RobotModel(RobotModelConfig(reflected_inertia=True))
    reflected = np.array(
        [
            PARAMS["drives"][f"iiwa_joint_{i}"]["rotor_inertia"]
            * PARAMS["drives"][f"iiwa_joint_{i}"]["gear_ratio"] ** 2
            for i in range(1, 8)
        ]
    )
    link_side = RobotModel(RobotModelConfig(reflected_inertia=False))
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.8, 0.1])
    M = []
    for m in (with_rotors, link_side):
        context = m.create_context()
        m.plant.SetPositions(context, q)
        M.append(m.plant.CalcMassMatrix(context))
    np.testing.assert_allclose(np.diag(M[0] - M[1]), reflected, rtol=1e-12)
    np.testing.assert_allclose(M[0] - M[1] - np.diag(reflected), 0.0, atol=1e-12)


def test_pad_mass_and_payload_come_from_configuration():
    base = RobotModel()
    heavy = RobotModel(RobotModelConfig(pad_mass_kg=0.5, payload=PayloadConfig(mass_kg=1.2, com_m=[0, 0.05, 0.08])))
    q = np.array([0.0, 0.6, 0.0, -1.0, 0.0, 0.8, 0.0])
    masses, gravity = [], []
    for m in (base, heavy):
        context = m.create_context()
        m.plant.SetPositions(context, q)
        masses.append(m.plant.CalcTotalMass(context))
        gravity.append(m.plant.CalcGravityGeneralizedForces(context))
    assert masses[1] - masses[0] == pytest.approx(0.15 + 1.2)
    assert abs(gravity[1][1] - gravity[0][1]) > 1.0  # 1.35 kg at ~0.8 m from joint 2
    with pytest.raises(ValueError, match="pad_mass_kg"):
        RobotModel(RobotModelConfig(pad_mass_kg=0.0)).create_context()
    with pytest.raises(ValueError, match=r"payload\.mass_kg"):
        RobotModel(RobotModelConfig(payload=PayloadConfig(mass_kg=-1.0)))


def test_config_loads_from_yaml(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("pad_mass_kg: 0.4\npayload:\n  mass_kg: 0.9\nreflected_inertia: false\n")
    config = RobotModelConfig.from_yaml(path)
    assert config.pad_mass_kg == 0.4 and config.payload.mass_kg == 0.9 and not config.reflected_inertia
    assert config.payload.com_m == PayloadConfig().com_m


def geometry_at(q):
    """(plant, its context, SceneGraph query object) of the robot + pad at positions ``q``."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    AddRobotModel(plant, config=RobotModelConfig())
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    return plant, plant_context, query


@pytest.mark.parametrize("pose", ["zero", "home"])
def test_no_part_of_the_robot_touches_another_in_working_poses(pose, q_home):
    _, _, query = geometry_at(np.zeros(7) if pose == "zero" else q_home)
    assert query.ComputePointPairPenetration() == []
    assert query.inspector().num_geometries() >= 9  # a capsule per link + the plate


def test_nothing_of_the_robot_pokes_through_the_touch_surface(q_home):
    """Points 1 mm above the plate must be outside every collision shape of the robot and pad."""
    plant, plant_context, query = geometry_at(q_home)
    X_WS = plant.CalcRelativeTransform(plant_context, plant.world_frame(), plant.GetFrameByName("touchpad_surface"))
    for x in np.linspace(-0.055, 0.055, 7):
        for y in np.linspace(-0.055, 0.055, 7):
            p_W = X_WS @ np.array([x, y, 0.001])
            distances = [d.distance for d in query.ComputeSignedDistanceToPoint(p_W)]
            assert min(distances) == pytest.approx(0.001, abs=1e-6), (x, y)
