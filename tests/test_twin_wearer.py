"""The twin's wearer: its intended motion, the subject's limb in the plant, the human torque
model with its motor noise, the two-state adaptation from what it feels, and that the twin
is not rigged: assistance that leads the arm where it is going lowers the wearer's effort
below no assistance, and a late or wrong reference raises it, above no assistance when
bad enough."""

from __future__ import annotations

import dataclasses
import inspect
import math
import time

import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import CubicSpline

from exoadapt.anthropometry import arm_segments, gravity_model, subject_profile
from exoadapt.control import emulator as emulator_module
from exoadapt.control.device import read_device
from exoadapt.control.emulator import MotorEmulator
from exoadapt.control.plant import GRAVITY_M_S2, ElbowPlant
from exoadapt.control.runner import SessionRequest, run_session
from exoadapt.control.telemetry import read_telemetry
from exoadapt.motion.synthetic import clip_seed, performed_angles
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, StudyUnit, controller_load
from exoadapt.subjects.sessions import (
    _wearer,
    exo_link,
    put_wearer_on,
    twin_plant,
    unassisted_record,
)
from exoadapt.twin.parameters import read_twin
from exoadapt.twin.wearer import (
    LIMIT_MARGIN_RAD,
    Adaptation,
    AssistanceModel,
    Effort,
    HumanControl,
    IntendedMotion,
    LimbDynamics,
    Wearer,
    assistance_features,
    configure_device,
    configure_plant,
    intended_motion,
    limb_setup,
    motor_noise,
)

DEVICE = read_device()
SPAN = DEVICE.limits.position
TWIN = read_twin()
CONTROL = HumanControl.of(TWIN)
ADAPTATION = Adaptation.of(TWIN)
HARDWARE = HardwareSetup()


def test_the_intended_motion_is_a_new_seeded_draw_inside_the_device_limits(catalogue):
    person, task = catalogue.cohort["S01"], catalogue.tasks["dumbbell_lift"]
    first = intended_motion(task, person, "right", 7, "trial-1", SPAN, max_duration_s=8)
    again = intended_motion(task, person, "right", 7, "trial-1", SPAN, max_duration_s=8)
    other = intended_motion(task, person, "right", 7, "trial-2", SPAN, max_duration_s=8)
    np.testing.assert_array_equal(first.q, again.q)
    assert not np.allclose(first.q, other.q)
    assert first.duration_s == pytest.approx(8.0)
    assert first.q.min() >= SPAN.low + LIMIT_MARGIN_RAD - 0.05
    assert first.q.max() <= SPAN.high - LIMIT_MARGIN_RAD + 1e-9
    # Not the synthetic library's clip of this subject and task (the training data).
    library = performed_angles(
        task, person, np.random.default_rng(clip_seed(7, "synthetic", "S01", task.id, "0")), 100
    )
    clip = np.deg2rad(library.arms["right"]["elbow_flexion"][: len(first.q)])
    assert np.max(np.abs(clip - first.q)) > 0.02
    # The spline gives the derivatives; at rest outside the recording.
    q, dq, _ = first.state(3.0)
    assert q == pytest.approx(float(np.interp(3.0, first.times, first.q)), abs=1e-3)
    slope = (first.state(3.001)[0] - first.state(2.999)[0]) / 0.002
    assert dq == pytest.approx(slope, rel=1e-3, abs=1e-4)
    assert first.state(-1.0) == (float(first.q[0]), 0.0, 0.0)
    with pytest.raises(ValueError, match="not the left arm"):
        intended_motion(task, person, "left", 7, "x", SPAN)


def test_the_intended_motion_brings_the_shoulders_flexion(catalogue):
    person, task = catalogue.cohort["S01"], catalogue.tasks["lift_water_bucket_20kg"]
    intent = intended_motion(task, person, "right", 7, "trial-1", SPAN, max_duration_s=8)
    assert intent.shoulder.shape == intent.q.shape
    assert np.ptp(intent.shoulder) > 0.05  # the bucket is lifted with the shoulder too
    assert intent.shoulder_at(3.0) == pytest.approx(np.interp(3.0, intent.times, intent.shoulder))
    upright = intent.upright()
    np.testing.assert_array_equal(upright.q, intent.q)
    assert not upright.shoulder.any()


def test_the_wearers_per_step_arithmetic_is_scipys_and_numpys_bit_for_bit(catalogue):
    # state, shoulder_at and AssistanceModel.torque skip the libraries' per-call set-up
    # (once per physics step); the numbers must be the libraries' own, to the last bit.
    person, task = catalogue.cohort["S01"], catalogue.tasks["lift_water_bucket_20kg"]
    intent = intended_motion(task, person, "right", 7, "trial-1", SPAN, max_duration_s=8)
    rng = np.random.default_rng(3)
    times = np.concatenate([intent.times, rng.uniform(-0.5, 8.5, 3000), np.arange(0, 8, 1e-3)])
    spline = CubicSpline(intent.times, intent.q, bc_type="clamped")
    for t in times.tolist():
        if intent.times[0] < t < intent.times[-1]:
            assert intent.state(t) == (float(spline(t)), float(spline(t, 1)), float(spline(t, 2)))
        assert intent.shoulder_at(t) == float(np.interp(t, intent.times, intent.shoulder))
    model = AssistanceModel(tuple(rng.normal(size=13)), tuple(rng.normal(size=13)))
    weights = np.asarray(model.fast) + np.asarray(model.slow)
    for q, dq in zip(rng.uniform(-0.5, 3.0, 500), rng.normal(0, 3, 500), strict=True):
        assert model.torque(q, dq) == float(assistance_features(q, dq)[0] @ weights)


def test_the_plant_carries_the_subjects_limb_and_load(catalogue):
    person, task = catalogue.cohort["S03"], catalogue.tasks["lift_water_bucket_20kg"]
    segments = arm_segments(person)
    model = gravity_model(person, task, "right")
    plant = ElbowPlant()
    link_mass, link_moment = exo_link(TWIN)
    configure_plant(plant, limb_setup(segments, task, person, worn=False))
    moment = plant.model_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert moment == pytest.approx(model.mass_kg * model.moment_arm_m, rel=1e-6)
    worn = ElbowPlant(armature_kg_m2=DEVICE.reflected_inertia_kg_m2)
    configure_plant(worn, limb_setup(segments, task, person))
    configure_device(worn, TWIN)
    worn_moment = worn.model_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert worn_moment == pytest.approx(moment + link_moment, rel=1e-6)
    assert worn.inertia_kg_m2() > plant.inertia_kg_m2()
    assert link_mass > 0
    # On the cuffs the wearer's own limb is what it moves; the device hangs on its hinge.
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=1)
    cuffed = twin_plant(unit, DEVICE, TWIN)
    human = cuffed.human_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert human == pytest.approx(moment, rel=1e-6)
    device = cuffed.device_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert device == pytest.approx(link_moment, rel=1e-6)


def test_the_wearer_alone_follows_the_intended_motion(catalogue):
    person, task = catalogue.cohort["S02"], catalogue.tasks["ok_gesture"]
    intent = intended_motion(task, person, "right", 3, "alone", SPAN, max_duration_s=5)
    plant = ElbowPlant()
    configure_plant(plant, limb_setup(arm_segments(person), task, person, worn=False))
    plant.set_shoulder_motion(intent.shoulder_at)
    wearer = Wearer(intent, LimbDynamics.of(plant), CONTROL, ADAPTATION, noise_seed=4)
    plant.reset(intent.q[0])
    while plant.time < intent.duration_s - 1e-9:
        plant.step(0.0, wearer(plant.time, plant.human_q, plant.human_dq), plant.timestep_s)
    record = wearer.record()
    effort = Effort.of(record)
    assert effort.rms_intent_error_rad < 0.01  # motor noise included
    assert effort.rms_torque_nm > 0.5  # the arm's weight, at least
    assert record["torque_interaction"].isna().all()  # nothing worn, nothing felt


def test_the_motor_noise_is_signal_dependent_seeded_and_slow():
    noise = motor_noise(20000, 0.001, 0.04, seed=3)
    assert noise.std() == pytest.approx(1.0)
    np.testing.assert_array_equal(noise, motor_noise(20000, 0.001, 0.04, seed=3))
    assert not np.allclose(noise, motor_noise(20000, 0.001, 0.04, seed=4))
    spectrum = np.abs(np.fft.rfft(noise)) ** 2
    frequency = np.fft.rfftfreq(noise.size, 0.001)
    assert spectrum[frequency < 5].sum() > 0.8 * spectrum.sum()  # muscle-filtered
    # Its SD is the noise coefficient times the command.
    steps = 3000
    intent = IntendedMotion.of(np.linspace(0, 3, 301), np.full(301, 1.2))
    quiet = dataclasses.replace(CONTROL, noise_cv=0.0)
    for control in (quiet, CONTROL):
        wearer = Wearer(intent, LimbDynamics(0.05, 0.0, 0.4), control, ADAPTATION, noise_seed=1)
        torques = np.array([wearer(k * 0.001, 1.2, 0.0) for k in range(steps)])
        command = 0.4 * GRAVITY_M_S2 * math.sin(1.2)
        if control.noise_cv == 0:
            np.testing.assert_allclose(torques, command)
        else:
            assert torques.std() / command == pytest.approx(control.noise_cv, rel=0.3)


def test_the_two_state_model_learns_a_field_fast_then_slowly():
    rng = np.random.default_rng(0)
    q = rng.uniform(0.1, 2.3, 4000)
    dq = rng.normal(0.0, 1.5, 4000)
    torque = 2.5 * np.sin(q) - 0.5 * dq
    at_once = dataclasses.replace(ADAPTATION, fast_retention=0.0, fast_rate=1.0, slow_rate=0.0)
    learned = AssistanceModel().learned(q, dq, torque, at_once)
    for angle, velocity in [(0.5, 0.0), (1.5, 1.0), (2.0, -2.0)]:
        assert learned.torque(angle, velocity) == pytest.approx(
            2.5 * math.sin(angle) - 0.5 * velocity, abs=0.08
        )
    # Smith et al.'s two processes on a constant field: the learned share follows the
    # model's recursion exactly (the error is the field's fit minus the expectation).
    model, fast, slow = AssistanceModel(), 0.0, 0.0
    for _ in range(30):
        model = model.learned(q, dq, torque, ADAPTATION)
        error = 1.0 - fast - slow
        fast = ADAPTATION.fast_retention * fast + ADAPTATION.fast_rate * error
        slow = ADAPTATION.slow_retention * slow + ADAPTATION.slow_rate * error
    share = model.torque(1.5, 0.0) / learned.torque(1.5, 0.0)
    assert share == pytest.approx(fast + slow, rel=0.02)
    assert 0.1 < share < 0.9  # partly learned after 30 movements
    off = dataclasses.replace(ADAPTATION, enabled=False)
    assert AssistanceModel().learned(q, dq, torque, off) == AssistanceModel()
    assert AssistanceModel().learned(q[:5], dq[:5], torque[:5], ADAPTATION) == AssistanceModel()


def _trial(unit, arm, label, tmp_path, twin, *, lead_s=0.0, mirrored=False, assistance=None):
    """One trial of the twin tracking the wearer's own intent replayed ``lead_s`` ahead
    (mirrored: the opposite motion): the wearer afterwards."""
    protocol = SessionProtocol(trial_duration_s=6.0)
    wearer = _wearer(unit, arm, label, protocol, assistance or AssistanceModel(), HARDWARE, twin)
    intent = wearer.intent
    q = intent.q
    if mirrored:  # the motion upside down within its range, blended in over the first second
        blend = np.clip(intent.times / 1.0, 0.0, 1.0)
        blend = blend * blend * (3 - 2 * blend)
        q = (1 - blend) * q + blend * (q.min() + q.max() - q)
    name = f"{label}-{lead_s}-{mirrored}-{time.time_ns()}"
    tmp_path.mkdir(parents=True, exist_ok=True)
    replay = tmp_path / f"{name}.parquet"
    IntendedMotion.of(intent.times, q).table().to_parquet(replay)

    def factory(drive, channel):
        plant = twin_plant(unit, drive, twin)
        return MotorEmulator.virtual(
            drive, channel, plant=plant, friction=twin.friction(), backlash=twin.backlash()
        )

    def put_in(emulator):
        put_wearer_on(emulator.plant, wearer, twin)
        emulator.set_human_torque(wearer)

    link_mass, link_moment = exo_link(twin)
    load = controller_load(unit.gravity[arm], link_moment, link_mass, DEVICE, "sustained")
    request = SessionRequest(
        subject=unit.person.id,
        task=unit.task.id,
        out=tmp_path / name,
        replay=replay,
        arm=arm,
        channel=f"rig-{time.time_ns()}",
        duration_s=intent.duration_s,
        timing="lockstep",
        lead_s=lead_s,
    )
    summary = run_session(request, emulator_setup=put_in, load=load, emulator_factory=factory)
    assert summary["stop_reason"] == "end_of_session"
    return wearer, tmp_path / name


def _effort_after_learning(unit, tmp_path, **reference):
    """The wearer's RMS torque in the third trial, having adapted over the first two."""
    assistance = AssistanceModel()
    for trial in range(3):
        wearer, _ = _trial(
            unit, "right", f"t{trial}", tmp_path, TWIN, assistance=assistance, **reference
        )
        assistance = wearer.assistance
    return Effort.of(wearer.record()).rms_torque_nm


def test_the_twin_is_not_rigged_effort_follows_the_quality_of_the_reference(catalogue, tmp_path):
    person, task = catalogue.cohort["S01"], catalogue.tasks["ok_gesture"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=11)
    protocol = SessionProtocol(trial_duration_s=6.0)
    # The same intended motion as the scored (third) trial, without the device.
    none = Effort.of(unassisted_record(unit, "right", "t2", protocol, HARDWARE, TWIN))
    good = _effort_after_learning(unit, tmp_path, lead_s=0.1)
    lagged = _effort_after_learning(unit, tmp_path, lead_s=-0.3)
    wrong = _effort_after_learning(unit, tmp_path, mirrored=True)
    print(
        f"RMS human torque: none {none.rms_torque_nm:.2f}, good {good:.2f}, "
        f"lagged {lagged:.2f}, wrong {wrong:.2f} N m"
    )
    assert good < 0.9 * none.rms_torque_nm
    assert lagged > 1.2 * good
    assert wrong > 1.2 * none.rms_torque_nm


def test_the_wearer_learns_from_the_cuff_never_from_the_drives_telemetry(
    catalogue, tmp_path, monkeypatch
):
    # Built from its intent, its limb, its control and its rates: no driver, no telemetry.
    assert set(inspect.signature(Wearer).parameters) == {
        "intent", "dynamics", "control", "adaptation", "assistance", "noise_seed", "timestep_s"
    }  # fmt: skip
    person, task = catalogue.cohort["S02"], catalogue.tasks["dumbbell_lift"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=3)
    honest, honest_folder = _trial(unit, "right", "t0", tmp_path / "a", TWIN, lead_s=0.05)
    # The drive now reports a torque three times the one it applies.
    original = emulator_module.reply_frame

    def lying(reply, device):
        return original(dataclasses.replace(reply, torque=3.0 * reply.torque), device)

    monkeypatch.setattr(emulator_module, "reply_frame", lying)
    fooled, fooled_folder = _trial(unit, "right", "t0", tmp_path / "b", TWIN, lead_s=0.05)
    reported = [
        read_telemetry(folder / "telemetry")["torque_measured"].abs().mean()
        for folder in (honest_folder, fooled_folder)
    ]
    assert reported[1] > 2.5 * reported[0]  # the telemetry changed...
    assert fooled.assistance == honest.assistance  # ...and what the wearer learned did not
    assert fooled.assistance != AssistanceModel()
    pd.testing.assert_frame_equal(fooled.record(), honest.record())


def test_with_adaptation_off_the_effort_does_not_fall_across_trials(catalogue, tmp_path):
    person, task = catalogue.cohort["S04"], catalogue.tasks["dumbbell_lift"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=8)
    efforts = {}
    for adapting in (False, True):
        twin = TWIN.with_model(wearer_adaptation=adapting)
        assistance, efforts[adapting] = AssistanceModel(), []
        for _ in range(4):  # the same intended motion, trial after trial
            wearer, _ = _trial(
                unit, "right", "same", tmp_path, twin, lead_s=0.05, assistance=assistance
            )
            assistance = wearer.assistance
            efforts[adapting].append(Effort.of(wearer.record()))
    print({k: [round(e.rms_torque_nm, 3) for e in v] for k, v in efforts.items()})
    still = [e.rms_torque_nm for e in efforts[False]]
    assert still == [still[0]] * 4  # nothing learned, nothing changes
    adapted = [e.rms_intent_error_rad for e in efforts[True]]
    assert adapted[-1] < adapted[0]  # the adapting wearer moves closer to its intent


def test_the_sustained_gravity_support_peaks_at_the_continuous_torque(catalogue):
    person, task = catalogue.cohort["S01"], catalogue.tasks["lift_water_bucket_20kg"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=1)
    link_mass, link_moment = exo_link(TWIN)
    sustained = controller_load(unit.gravity["left"], link_moment, link_mass, DEVICE, "sustained")
    full = controller_load(unit.gravity["left"], link_moment, link_mass, DEVICE, "full")
    assert sustained.peak_torque_nm == pytest.approx(DEVICE.limits.continuous_torque_nm)
    model = unit.gravity["left"]
    assert full.moment_kg_m == pytest.approx(model.mass_kg * model.moment_arm_m + link_moment)
    # A light arm within the continuous torque is compensated in full.
    light = dataclasses.replace(model, mass_kg=0.5, moment_arm_m=0.2)
    small = controller_load(light, link_moment, link_mass, DEVICE, "sustained")
    assert small == controller_load(light, link_moment, link_mass, DEVICE, "full")
    with pytest.raises(ValueError):
        dataclasses.replace(SessionProtocol(), gravity_support="most")
