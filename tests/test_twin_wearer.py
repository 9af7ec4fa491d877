"""The twin's wearer: its intended motion, the subject's limb in the plant, the human torque
model, the learned model of the assistance, and that the twin is not rigged: assistance
that leads the arm where it is going lowers the wearer's effort below no assistance, and a
late or wrong reference raises it, above no assistance when bad enough."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from exoadapt.anthropometry import arm_segments, gravity_model, subject_profile
from exoadapt.control.device import read_device
from exoadapt.control.plant import GRAVITY_M_S2, ElbowPlant
from exoadapt.control.runner import SessionRequest, run_session
from exoadapt.motion.synthetic import clip_seed, performed_angles
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, StudyUnit, controller_load
from exoadapt.subjects.sessions import exo_link, learn_assistance, unassisted_record
from exoadapt.twin.wearer import (
    LIMIT_MARGIN_RAD,
    AssistanceModel,
    Effort,
    IntendedMotion,
    LimbDynamics,
    Wearer,
    configure_plant,
    intended_motion,
    limb_setup,
)

DEVICE = read_device()
SPAN = DEVICE.limits.position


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


def test_the_plant_carries_the_subjects_limb_and_load(catalogue):
    person, task = catalogue.cohort["S03"], catalogue.tasks["lift_water_bucket_20kg"]
    segments = arm_segments(person)
    model = gravity_model(person, task, "right")
    plant = ElbowPlant()
    link_mass, link_moment = exo_link(plant)
    configure_plant(plant, limb_setup(segments, task, person, worn=False))
    moment = plant.model_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert moment == pytest.approx(model.mass_kg * model.moment_arm_m, rel=1e-6)
    worn = ElbowPlant(armature_kg_m2=DEVICE.reflected_inertia_kg_m2)
    configure_plant(worn, limb_setup(segments, task, person))
    worn_moment = worn.model_gravity_torque(math.pi / 2) / GRAVITY_M_S2
    assert worn_moment == pytest.approx(moment + link_moment, rel=1e-6)
    assert worn.inertia_kg_m2() > plant.inertia_kg_m2()
    assert link_mass > 0


def test_the_wearer_alone_follows_the_intended_motion(catalogue):
    person, task = catalogue.cohort["S02"], catalogue.tasks["ok_gesture"]
    intent = intended_motion(task, person, "right", 3, "alone", SPAN, max_duration_s=5)
    plant = ElbowPlant()
    configure_plant(plant, limb_setup(arm_segments(person), task, person, worn=False))
    wearer = Wearer(intent, LimbDynamics.of(plant))
    plant.reset(intent.q[0])
    while plant.time < intent.duration_s - 1e-9:
        plant.step(0.0, wearer(plant.time, plant.q, plant.dq), plant.timestep_s)
    effort = Effort.of(wearer.record())
    assert effort.rms_intent_error_rad < 0.005
    assert effort.rms_torque_nm > 0.5  # the arm's weight, at least


def test_the_wearers_model_of_the_assistance_is_learned_from_the_device_torque():
    rng = np.random.default_rng(0)
    q = rng.uniform(0.1, 2.3, 4000)
    dq = rng.normal(0.0, 1.5, 4000)
    torque = 2.5 * np.sin(q) - 0.5 * dq
    learned = AssistanceModel().learned(q, dq, torque, rate=1.0)
    half = AssistanceModel().learned(q, dq, torque, rate=0.5)
    for angle, velocity in [(0.5, 0.0), (1.5, 1.0), (2.0, -2.0)]:
        expected = 2.5 * math.sin(angle) - 0.5 * velocity
        assert learned.torque(angle, velocity) == pytest.approx(expected, abs=0.08)
        assert half.torque(angle, velocity) == pytest.approx(expected / 2, abs=0.05)
    assert AssistanceModel().learned(q[:5], dq[:5], torque[:5], 1.0) == AssistanceModel()


def _effort_after_learning(unit, arm, lead_s, mirrored, tmp_path, protocol, load):
    """The wearer's RMS torque in the third trial tracking its own intent replayed with
    ``lead_s`` (mirrored: the opposite motion), having learned from the first two."""
    assistance = AssistanceModel()
    for trial in range(3):
        intent = intended_motion(
            unit.task, unit.person, arm, unit.seed, f"t{trial}", SPAN, protocol.trial_duration_s
        )
        q = intent.q[0] + intent.q.max() - intent.q if mirrored else intent.q
        replay = tmp_path / f"{lead_s}-{mirrored}-{trial}.parquet"
        IntendedMotion.of(intent.times, q).table().to_parquet(replay)
        wearer = Wearer(intent, LimbDynamics(1.0, 0.0, 0.0), assistance=assistance)

        def put_wearer_in(emulator, wearer=wearer, intent=intent):
            configure_plant(emulator.plant, limb_setup(unit.segments, unit.task, unit.person))
            emulator.plant.reset(intent.q[0])
            wearer.dynamics = LimbDynamics.of(emulator.plant)
            emulator.set_human_torque(wearer)

        out = tmp_path / f"{lead_s}-{mirrored}-session-{trial}"
        request = SessionRequest(
            subject=unit.person.id,
            task=unit.task.id,
            out=out,
            replay=replay,
            arm=arm,
            channel=f"rig-{time.time_ns()}",
            duration_s=intent.duration_s,
            timing="lockstep",
            lead_s=lead_s,
        )
        run_session(request, emulator_setup=put_wearer_in, load=load)
        assistance = learn_assistance(assistance, out, wearer.control)
    return Effort.of(wearer.record()).rms_torque_nm


def test_the_twin_is_not_rigged_effort_follows_the_quality_of_the_reference(catalogue, tmp_path):
    person, task = catalogue.cohort["S01"], catalogue.tasks["ok_gesture"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=11)
    protocol = SessionProtocol(trial_duration_s=6.0)
    hardware = HardwareSetup()
    link_mass, link_moment = exo_link(ElbowPlant())
    load = controller_load(unit.gravity["right"], link_moment, link_mass, DEVICE, "sustained")
    # The same intended motion as the scored (third) trial, without the device.
    none = Effort.of(unassisted_record(unit, "right", "t2", protocol, hardware))
    good = _effort_after_learning(unit, "right", 0.1, False, tmp_path, protocol, load)
    lagged = _effort_after_learning(unit, "right", -0.3, False, tmp_path, protocol, load)
    wrong = _effort_after_learning(unit, "right", 0.0, True, tmp_path, protocol, load)
    print(
        f"RMS human torque: none {none.rms_torque_nm:.2f}, good {good:.2f}, "
        f"lagged {lagged:.2f}, wrong {wrong:.2f} N m"
    )
    assert good < 0.85 * none.rms_torque_nm
    assert lagged > 1.2 * good
    assert wrong > 1.2 * none.rms_torque_nm


def test_the_sustained_gravity_support_peaks_at_the_continuous_torque(catalogue):
    person, task = catalogue.cohort["S01"], catalogue.tasks["lift_water_bucket_20kg"]
    unit = StudyUnit.of(subject_profile(person, (task,)), task, seed=1)
    link_mass, link_moment = exo_link(ElbowPlant())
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
