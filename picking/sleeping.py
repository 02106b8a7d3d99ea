"""Objects at rest sleep (ours; ``physics.object_sleep``): their joints are locked while nothing that moves is
near them, so the contact solver leaves them out, and unlocked the moment the robot or a moving object comes
within ``physics.sleep_margin``.

Why: most of the simulator's time is the contact among objects, bin and fingers, and most objects spend most
of a primitive lying still while the hand works on one of them (wall time per simulated second here: 0.8-1.4
with four objects at rest, 0.5-0.8 with the same objects locked). Game physics engines do the same
("sleeping" or "deactivated" bodies).

The rule, checked before every 10 ms of simulated time (:meth:`ObjectSleep.update`):

* **awake** are the objects the robot's geometry is within the margin of, the objects moving faster than
  ``sleep_speed``, the objects that have not yet been at rest for ``sleep_after`` seconds (an object in
  flight is that slow for a moment at most), and, transitively, every object within the margin of an awake
  one (a stack wakes as a whole);
* every other object is asleep: locked where it lies, at zero velocity. Unlocked, it starts from rest, which
  is where it was.

A sleeping object cannot be pushed, so everything that could push it wakes it first: the robot, and any
awake object, at the margin's distance, checked every 10 ms (at 1 m/s an object covers 1 cm in that time).
"""

from __future__ import annotations

import numpy as np
from pydrake.all import MultibodyPlant, SceneGraph

CHECK_PERIOD = 0.01  # s of simulated time between two checks (the executor's tick)


class ObjectSleep:
    """Locks and unlocks the station's object joints (see the module docstring)."""

    def __init__(self, plant: MultibodyPlant, scene_graph: SceneGraph, robot_instances, margin: float,
                 speed: float, after: float, object_joint, object_body):
        self.plant, self.scene_graph = plant, scene_graph
        self._joint, self._body = object_joint, object_body  # the station's: object -> its joint, its body
        self.margin, self.speed, self.after = float(margin), float(speed), float(after)
        inspector = scene_graph.model_inspector()
        robot = {int(i) for i in robot_instances}
        self._robot_geometries: set = set()
        for geometry in inspector.GetAllGeometryIds():
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
            if body is not None and int(body.model_instance()) in robot:
                self._robot_geometries.add(geometry)
        self._objects: dict = {}  # geometry id -> object, for the objects in the source bin (wake, forget)
        self._rest_since: dict[str, float] = {}  # object body name -> simulated time it came to rest
        self.asleep: set[str] = set()

    def wake(self, obj) -> None:
        """An object was put somewhere (placed, respawned: its joint unlocked by the station): awake, tracked."""
        inspector = self.scene_graph.model_inspector()
        for geometry in inspector.GetGeometries(self.plant.GetBodyFrameIdOrThrow(self._body(obj).index())):
            self._objects[geometry] = obj
        self._rest_since.pop(obj.body_name, None)
        self.asleep.discard(obj.body_name)

    def forget(self, obj) -> None:
        """An object left the episode (parked: locked far away by the station)."""
        self._objects = {g: o for g, o in self._objects.items() if o is not obj}
        self._rest_since.pop(obj.body_name, None)
        self.asleep.discard(obj.body_name)

    def update(self, plant_context, root_context) -> None:
        """Wakes and puts to sleep (see the module docstring); before each CHECK_PERIOD of simulation."""
        objects = {o.body_name: o for o in self._objects.values()}
        now = root_context.get_time()
        restless = set()  # awake objects that may not sleep yet
        for name, obj in objects.items():
            if name in self.asleep:
                continue
            v = self.plant.EvalBodySpatialVelocityInWorld(plant_context, self._body(obj)).translational()
            if float(np.linalg.norm(v)) > self.speed:
                self._rest_since.pop(name, None)
                restless.add(name)
            elif now - self._rest_since.setdefault(name, now) < self.after - 1e-9:
                restless.add(name)
        if not self.asleep and len(restless) == len(objects):
            return  # nothing sleeps and nothing may: no distances needed
        query = self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(root_context))
        near: dict[str, set[str]] = {name: set() for name in objects}
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.margin):
            a, b = self._objects.get(pair.id_A), self._objects.get(pair.id_B)
            if a is not None and b is not None:
                near[a.body_name].add(b.body_name)
                near[b.body_name].add(a.body_name)
            elif (a or b) is not None and (pair.id_A in self._robot_geometries or pair.id_B in self._robot_geometries):
                restless.add((a or b).body_name)
        awake, frontier = set(restless), list(restless)
        while frontier:  # everything within the margin of an awake object wakes too
            for other in near[frontier.pop()] - awake:
                awake.add(other)
                frontier.append(other)
        for name, obj in objects.items():
            if name in awake and name in self.asleep:
                self._joint(obj).Unlock(plant_context)
                self.asleep.discard(name)
                self._rest_since.pop(name, None)
            elif name not in awake and name not in self.asleep:
                self._joint(obj).Lock(plant_context)  # also sets its velocity to zero
                self.asleep.add(name)
