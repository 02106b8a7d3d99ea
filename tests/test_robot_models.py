"""The arm's model (scenario ``robot.model``): the Panda's joint limits are its model file's, an FR3 gets
Franka's FR3 limits in the control plant, so IK never returns a posture the FR3 would refuse."""

from __future__ import annotations

import dataclasses

import numpy as np

from picking.cell import ARM_JOINT_LIMITS, TCP_FRAME
from picking.robot import READY_Q, make_control_plant, solve_arm_ik
from picking.scenario import load_scenario


def _plant(model: str):
    scenario = load_scenario("random")
    return make_control_plant(dataclasses.replace(scenario, robot=dataclasses.replace(scenario.robot, model=model)))


def test_each_model_has_its_joint_limits():
    for model in ("panda", "fr3"):
        plant = _plant(model)
        np.testing.assert_allclose(plant.GetPositionLowerLimits(), ARM_JOINT_LIMITS[model][0])
        np.testing.assert_allclose(plant.GetPositionUpperLimits(), ARM_JOINT_LIMITS[model][1])


def test_fr3_ik_keeps_its_limits_where_the_panda_would_not():
    panda, fr3 = _plant("panda"), _plant("fr3")
    q = READY_Q.copy()
    q[5] = 0.15  # joint 6 inside the Panda's range, under the FR3's lower limit (0.5445 rad)
    context = panda.CreateDefaultContext()
    panda.SetPositions(context, q)
    X_WT = panda.GetFrameByName(TCP_FRAME).CalcPoseInWorld(context)
    q_panda = solve_arm_ik(panda, TCP_FRAME, X_WT, q)
    assert q_panda is not None and np.allclose(q_panda, q, atol=1e-2)  # the Panda keeps its posture
    q_fr3 = solve_arm_ik(fr3, TCP_FRAME, X_WT, q)
    lower, upper = ARM_JOINT_LIMITS["fr3"]
    assert q_fr3 is None or (np.all(q_fr3 >= np.asarray(lower) - 1e-6) and np.all(q_fr3 <= np.asarray(upper) + 1e-6))


def _fresh_ik(plant, X_WF, q_guess, q_nominal, limit_margin):
    """The IK as it was before ArmIK kept its program: one InverseKinematics built for the call."""
    from pydrake.all import InverseKinematics, RotationMatrix, Solve

    ik = InverseKinematics(plant, with_joint_limits=False)
    frame = plant.GetFrameByName(TCP_FRAME)
    p = X_WF.translation()
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p - 1e-4, p + 1e-4)
    ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(), X_WF.rotation(), 1e-3)
    prog, q = ik.get_mutable_prog(), ik.q()
    prog.AddBoundingBoxConstraint(plant.GetPositionLowerLimits() + limit_margin,
                                  plant.GetPositionUpperLimits() - limit_margin, q)
    prog.AddQuadraticErrorCost(np.eye(7), q_guess if q_nominal is None else q_nominal, q)
    prog.SetInitialGuess(q, q_guess)
    result = Solve(prog)
    return result.GetSolution(q) if result.is_success() else None


def test_the_kept_ik_program_gives_a_fresh_programs_solutions_bit_for_bit():
    from pydrake.all import RigidTransform

    from picking.robot import IK_LIMIT_MARGIN, ArmIK

    plant = _plant("panda")
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(TCP_FRAME)
    rng = np.random.default_rng(0)
    arm_ik = ArmIK(plant, TCP_FRAME, IK_LIMIT_MARGIN)
    answers = []
    for k in range(24):
        q = READY_Q + rng.uniform(-0.6, 0.6, 7)
        plant.SetPositions(context, q)
        X = frame.CalcPoseInWorld(context)
        if k % 6 == 5:  # out of reach: a failure in between must not change the next answer
            X = RigidTransform(X.rotation(), X.translation() + [2.0, 0.0, 0.0])
        guess, nominal = READY_Q + rng.uniform(-0.2, 0.2, 7), (READY_Q if k % 2 else None)
        kept, fresh = arm_ik.solve(X, guess, nominal), _fresh_ik(plant, X, guess, nominal, IK_LIMIT_MARGIN)
        assert (kept is None) == (fresh is None), k
        if kept is not None:
            assert np.array_equal(kept, fresh), k
        answers.append(kept is not None)
    assert 10 <= sum(answers) < 24  # both kinds of answer were compared
