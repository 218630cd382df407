"""The closed-loop diagram and the paper's experiment, end to end."""

import json

import numpy as np
import pytest

from drake_vio import cli
from drake_vio.block_diagram import (
    DIAGRAM_DIR,
    closed_loop_dot,
    dot_digest,
    svg_digest,
)
from drake_vio.diagram import BLOCKS, build_closed_loop
from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate


@pytest.fixture(scope="module")
def realistic_handles():
    return build_closed_loop(load_scenario(name="realistic"), geometry=True)


def test_every_block_is_present_by_name(realistic_handles):
    diagram = realistic_handles.diagram
    names = {s.get_name() for s in diagram.GetSystems()}
    assert set(BLOCKS) <= names
    assert "control_hold" in names  # 1 kHz zero-order hold
    # Without geometry (no Meshcat): every block but SceneGraph.
    bare = build_closed_loop(load_scenario(name="realistic"))
    names = {s.get_name() for s in bare.diagram.GetSystems()}
    assert "scene_graph" not in names
    assert set(BLOCKS) - {"scene_graph"} <= names
    assert bare.scene_graph is None
    assert bare.plant.num_collision_geometries() == 0


@pytest.mark.slow
def test_geometry_changes_nothing_along_the_run():
    """SceneGraph is there to draw the arm: with it (collision geometry
    and contact queries included) the closed loop computes the same
    trajectory as without."""
    scenario = load_scenario(name="realistic", text="duration: 1.5")
    runs = []
    for geometry in (False, True):
        handles, data, _, _ = simulate(scenario, progress=False,
                                    geometry=geometry)
        assert (handles.plant.num_collision_geometries() > 0) == geometry
        runs.append(data["state"][1])
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12)


def test_every_input_port_is_connected(realistic_handles):
    diagram = realistic_handles.diagram
    plant = realistic_handles.plant
    connected = {(system.get_name(), int(index))
                 for system, index in diagram.connection_map().keys()}
    required = {plant.get_actuation_input_port().get_name(),
                plant.get_applied_generalized_force_input_port().get_name()}
    optional = {i for i in range(plant.num_input_ports())
                if plant.get_input_port(i).get_name() not in required}
    missing = []
    for system in diagram.GetSystems():
        for i in range(system.num_input_ports()):
            if system is plant and i in optional:
                continue
            if system.get_name() == "scene_graph":
                continue  # SceneGraph's per-source pose ports
            if (system.get_name(), i) not in connected:
                missing.append(f"{system.get_name()}."
                               f"{system.get_input_port(i).get_name()}")
    assert missing == []


@pytest.mark.parametrize("text, in_loop, source", [
    ("", True, "observer"),
    ("loop: {feedback: proprioceptive}", False, "encoder_pose"),
    ("controller: {feedback: proprioceptive}", False, "encoder_pose"),
    ("loop: {controller_law: joint_space_ik}", False, None),
    ("loop: {controller_law: joint_space_ik, feedback: proprioceptive}",
     False, None),
])
def test_the_loop_section_decides_where_the_pose_comes_from(text, in_loop,
                                                            source):
    """diagram.py wires the controller's estimated_pose from the observer
    or from the EncoderPose block (the observer then runs beside the
    loop, its residual inputs unconnected), and the ClosedLoop carries
    that decision for the run's monitor."""
    loop = build_closed_loop(load_scenario(name="realistic", text=text),
                             log=False)
    assert loop.estimate_in_loop is in_loop
    assert (loop.encoder_pose is None) == (source != "encoder_pose")
    assert loop.observer is not None  # beside the loop when not in it
    if source is None:
        return
    feeds = {(system.get_name(), system.get_input_port(int(i)).get_name()):
             (other.get_name(), other.get_output_port(int(j)).get_name())
             for (system, i), (other, j) in
             loop.diagram.connection_map().items()}
    assert feeds[("controller", "estimated_pose")] == (source, "pose")
    assert (("controller", "observer_residual") in feeds) is in_loop
    if source == "encoder_pose":
        assert feeds[("encoder_pose", "joint_state")] == (
            "encoders", "joint_state")


def test_the_diagram_has_no_algebraic_loop(realistic_handles):
    """Build() succeeded; evaluating the torque at t = 0 must not recurse
    into itself (Drake raises on a real algebraic loop)."""
    diagram = realistic_handles.diagram
    context = diagram.CreateDefaultContext()
    realistic_handles.plant.SetPositions(
        realistic_handles.plant.GetMyMutableContextFromRoot(context),
        realistic_handles.q0)
    diagram.ExecuteInitializationEvents(context)
    controller = realistic_handles.controller
    torque = controller.GetOutputPort("torque").Eval(
        controller.GetMyContextFromRoot(context))
    assert np.all(np.isfinite(torque))
    for output in ("pose", "estimate", "mode"):
        observer = realistic_handles.observer
        port = observer.GetOutputPort(output).get_index()
        assert not any(observer.HasDirectFeedthrough(i, port)
                       for i in range(observer.num_input_ports()))


def test_committed_block_diagram_matches_the_code():
    svg = (DIAGRAM_DIR / "closed_loop.svg").read_text()
    dot = closed_loop_dot()
    assert svg_digest(svg) == dot_digest(dot), (
        "diagrams/closed_loop.svg is stale: run `drake-vio diagram`")
    assert (DIAGRAM_DIR / "closed_loop.dot").read_text() == dot
    for block in BLOCKS:
        assert block in dot


def test_committed_hydraulic_block_diagram_matches_the_code():
    svg = (DIAGRAM_DIR / "hydraulic_loop.svg").read_text()
    dot = closed_loop_dot(load_scenario(name="hydraulic"))
    assert svg_digest(svg) == dot_digest(dot), (
        "diagrams/hydraulic_loop.svg is stale: run `drake-vio diagram "
        "--scenario-name hydraulic --out diagrams/hydraulic_loop.svg`")
    assert (DIAGRAM_DIR / "hydraulic_loop.dot").read_text() == dot
    for block in ("lift_cylinder", "tilt_cylinder", "actuator_controller",
                  "rotary_actuators", "actuation_mux"):
        assert block in dot


def _run(name, text=None):
    scenario = load_scenario(name=name, text=text)
    handles, data, wall, status = simulate(scenario, progress=False)
    s = series(scenario, handles, data)
    return scenario, metrics(scenario, handles, data, wall, s, status)


@pytest.fixture(scope="module")
def paper():
    return _run("paper")


@pytest.mark.slow
def test_paper_scenario_tracks_the_square(paper):
    _, m = paper
    assert m["warnings"] == []
    assert m["tracking"]["rms_position_error_m"] <= 1e-4
    assert m["tracking"]["rms_attitude_error_deg"] <= 0.01
    assert m["torque"]["saturated_fraction"] == 0
    assert m["torque"]["peak_demand_fraction"] <= 1
    assert m["joints"]["peak_speed_fraction"] <= 1


@pytest.mark.slow
def test_paper_scenario_observer_converges_within_3_s(paper):
    _, m = paper
    assert m["observer"]["attitude_converged_s"] <= 3.0
    assert m["observer"]["position_converged_s"] <= 3.0
    assert m["tracking"]["engaged_at_s"] <= 3.0


@pytest.fixture(scope="module")
def realistic():
    return _run("realistic")


@pytest.mark.slow
def test_realistic_scenario(realistic):
    scenario, m = realistic
    assert m["warnings"] == []
    assert m["tracking"]["rms_position_error_m"] <= 5e-3
    assert m["tracking"]["rms_attitude_error_deg"] <= 0.3
    assert m["torque"]["peak_demand_fraction"] <= 1
    assert m["torque"]["saturated_fraction"] == 0
    # No spurious jumps after convergence.
    settled = m["observer"]["attitude_converged_s"]
    assert settled is not None
    assert all(t <= settled for t in m["observer"]["jump_times_s"])
    engaged = m["tracking"]["engaged_at_s"]
    assert all(t <= engaged + 0.5
               for t in m["tracking"]["controller_jump_times_s"])


@pytest.mark.parametrize("text, message", [
    ("controller: {kd: 3}", "unknown scenario field 'controller.kd'"),
    ("controller: {k_d: fast}", "'controller.k_d' must be a number"),
])
def test_simulate_bad_scenario_text(tmp_path, capsys, text, message):
    out = tmp_path / "run"
    status = cli.main(["simulate", "--scenario-text", text, "--out",
                       str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and message in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_simulate_unreadable_file_and_missing_parent(tmp_path, capsys):
    status = cli.main(["simulate", "--scenario", str(tmp_path / "no.yaml"),
                       "--out", str(tmp_path / "run")])
    assert status == 2
    assert "cannot read" in capsys.readouterr().err
    status = cli.main(["simulate", "--out", str(tmp_path / "a" / "b")])
    assert status == 2
    assert "parent folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_nan_encoders_are_a_clear_error(realistic_handles):
    diagram = realistic_handles.diagram
    context = diagram.CreateDefaultContext()  # encoders not yet sampled
    controller = realistic_handles.controller
    with pytest.raises(RuntimeError, match="joint_state input is not"):
        controller.GetOutputPort("torque").Eval(
            controller.GetMyContextFromRoot(context))


@pytest.mark.slow
def test_simulate_writes_results(tmp_path):
    """The files, and metrics that agree with the log they come from."""
    out = tmp_path / "short"
    status = cli.main(["simulate", "--scenario-text",
                       "duration: 4.0\ntrajectory: {start_s: 1.5, "
                       "seconds_per_side: 2.0}", "--out", str(out)])
    assert status == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"metrics.json", "log.npz", "path_3d.png",
                     "estimation_error.png", "tracking_error.png",
                     "torques.png", "replay.html", "scenario.yaml",
                     "provenance.json", "truth.tum", "estimate.tum"}
    result = json.loads((out / "metrics.json").read_text())
    log = np.load(out / "log.npz")
    t = log["state_t"]
    start, end = result["tracking"]["window_s"]
    assert (start, end) == (1.5, 4.0)  # the lap clipped to the run
    lap = (t >= start) & (t <= end)
    for key in ("position_m", "attitude_deg"):
        series = log[f"tracking_{key}"][lap]
        name = key.split("_")[0]
        assert result["tracking"][f"rms_{name}_error_{key.split('_')[1]}"] \
            == pytest.approx(np.sqrt(np.mean(series**2)), rel=1e-12)
        assert result["tracking"][f"max_{name}_error_{key.split('_')[1]}"] \
            == pytest.approx(series.max(), rel=1e-12)
    assert result["observer"]["jumps"] == log["observer_mode"][-1, 0]
    np.testing.assert_allclose(result["torque"]["peak_abs_nm"],
                               np.abs(log["torque"]).max(axis=0))
    assert result["status"] == "ok"
    assert result["observer"]["max_orthonormality_error"] < 1e-12


def test_friction_compensation_does_not_chatter_on_noisy_velocities():
    """Realistic encoder velocity noise (1e-3 rad/s) around zero, through
    the controller the realistic scenario builds (its hold torque, whose
    friction compensation is the float form the controller runs): the
    compensation moves the torque by ~F_C σ_v/ε_c, a few % of F_C, where a
    sign-like model (ε → 0) would flip it by ±F_C."""
    from drake_vio.diagram import build_closed_loop
    scenario = load_scenario(name="realistic")
    sigma_v = scenario.encoders.velocity_noise_rad_s
    spreads = {}
    for epsilon in (scenario.controller.friction_compensation_epsilon,
                    1e-6):
        scenario.controller.friction_compensation_epsilon = epsilon
        handles = build_closed_loop(scenario, log=False)
        controller, q0 = handles.controller, handles.q0
        context = controller.CreateDefaultContext()
        controller.GetInputPort("observer_residual").FixValue(context, [1.0])
        joint_state = controller.GetInputPort("joint_state")
        joint_state.FixValue(context, np.r_[q0, np.zeros(6)])
        controller.ExecuteInitializationEvents(context)  # q_hold = q0
        torque = controller.GetOutputPort("torque")
        at_rest = torque.Eval(context).copy()
        kd = np.array(controller.config.hold_kd)
        rng = np.random.default_rng(0)
        samples = []
        for v in rng.normal(0.0, sigma_v, size=(400, 6)):
            joint_state.FixValue(context, np.r_[q0, v])
            samples.append(torque.Eval(context) - at_rest + kd * v)
        spreads[epsilon] = np.std(samples, axis=0)
    coulomb = np.array(controller.config.friction.coulomb)
    smooth, sign_like = spreads.values()
    assert np.all(smooth < 0.1 * coulomb)
    assert np.all(sign_like > 0.9 * coulomb)


def test_a_square_the_arm_cannot_reach_is_a_one_line_error():
    """Found by tests/test_fuzz_scenario.py: a 6 m square made the start
    pose's IK raise a RuntimeError from inside the build."""
    from drake_vio.validation import ScenarioError
    scenario = load_scenario(text="trajectory: {side: 6.0}")
    with pytest.raises(ScenarioError, match="trajectory: the arm cannot "
                       "reach the square") as info:
        build_closed_loop(scenario, log=False)
    assert "\n" not in str(info.value)
