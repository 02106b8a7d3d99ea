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
