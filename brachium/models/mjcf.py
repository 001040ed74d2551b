"""The bare two-link arm as MJCF (MuJoCo's model format), from brachium's own parameters.

Used to validate the skeletal dynamics against MuJoCo and to benchmark against it; no MuJoCo
import here.
"""

from __future__ import annotations

from brachium.models.skeleton import TABLE_II, Segments


def arm_mjcf(s: Segments = TABLE_II, gravity: float = 9.81, timestep: float = 1e-4) -> str:
    """MJCF of the two-link arm in MuJoCo's x-z plane (brachium's y is MuJoCo's z).

    Hinges about -y so that θ > 0 lifts the hanging arm forward (+x); COMs at -r along the link;
    diagonal inertia about the COM (only the hinge-axis entry matters in the plane); joint
    damping from the segments; torque motors ``tau_shoulder``, ``tau_elbow`` (gear 1); RK4
    with ``timestep`` [s]; contacts off; a ``hand`` site at the forearm tip.
    """
    return f"""
<mujoco model="brachium_arm">
  <compiler angle="radian"/>
  <option timestep="{timestep}" integrator="RK4" gravity="0 0 {-gravity}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="upper_arm" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 -1 0" damping="{s.damping}" armature="0"/>
      <inertial pos="0 0 {-s.r1}" mass="{s.m1}" diaginertia="{s.i1} {s.i1} {s.i1}"/>
      <body name="forearm" pos="0 0 {-s.l1}">
        <joint name="elbow" type="hinge" axis="0 -1 0" damping="{s.damping}" armature="0"/>
        <inertial pos="0 0 {-s.r2}" mass="{s.m2}" diaginertia="{s.i2} {s.i2} {s.i2}"/>
        <site name="hand" pos="0 0 {-s.l2}"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau_shoulder" joint="shoulder" gear="1"/>
    <motor name="tau_elbow" joint="elbow" gear="1"/>
  </actuator>
</mujoco>
"""
