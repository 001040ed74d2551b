"""The registered environments, one class per id, documented as gymnasium documents its own.

Importing :mod:`brachium.rl` registers them with gymnasium (when the ``rl`` extra is
installed)::

    import gymnasium as gym
    import brachium.rl

    gym.register_envs(brachium.rl)            # optional: tells linters the import is used
    env = gym.make("brachium/ElbowReach-v0", target_deg=110)

or, without the import, ``gym.make("brachium.rl:brachium/ElbowReach-v0")`` (gymnasium's
``module:id`` form imports the module first).
"""

from __future__ import annotations

from brachium.rl.env import BrachiumEnv

_ACTIONS = """
    ## Action Space

    By ``action_mode`` (n = the model's muscles):

    | action_mode | space | excitation u per muscle |
    |---|---|---|
    | ``continuous`` (default) | ``Box(-1, 1, (n,), float32)`` | by ``action_map`` (below) |
    | ``increment`` | ``Discrete(1 + 2n)`` | 0 holds; 2i + 1, 2i + 2: muscle i ± 0.5 % |
    | ``levels`` | ``MultiDiscrete([10] * n)`` | level / 10 |

    ``action_map`` (``continuous`` only; a clipped to [-1, 1]): ``"linear"`` (default)
    u = (a + 1) / 2; ``"sigmoid"`` (MyoSuite's) u = 1 / (1 + exp(−5 (a − 0.5))), so a zero
    action is 7.6 % (0.055 % at a = −1, 92.4 % at a = 1). ``increment`` (Noorani et al. 2025)
    holds the excitations between steps (``INCREMENT`` per action); ``levels`` is Ko et al.
    2018's code's. A non-finite action, one of the wrong size or one outside its discrete
    space raises ``ParameterError`` naming it.
"""

_REWARDS = """
    ## Rewards

    By ``reward`` (:mod:`brachium.rl.rewards`), per step:

    | reward | per step | success | failure |
    |---|---|---|---|
    | ``task`` (default) | −running cost − distance / scale × dt | +1 | −1 |
    | ``ocp`` | −running cost + γΦ(s') − Φ(s); end: −ln(1+E) − 5 E_T + 1 in band | – | −1, end |
    | ``noorani2025`` (elbow) | −0.1 e² − 0.1 ω² + 1 in the band | +50 | −10 (or time-out) |
    | ``ko2018`` | exp(−10 Σ(q − q_ref)²) − 10⁻⁴ Σ level² + exp(−50 e²) | – | −1 |

    ``ocp`` (:func:`brachium.rl.rewards.ocp_reward`) is the OCP's problem as a return, whose
    optimum is the OCP's: E the task's terminal costs, E_T = (d / tolerance)² + (speed /
    speed tolerance)² the stand-in for the final-state constraint (both also paid where a
    failure ends the episode), Φ = −w d / scale the potential of the shaping (weight
    ``shaping_weight``, discount ``discount``), which changes no optimum; its episodes run the
    whole horizon unless ``terminate_on_success=True``.
    The running cost is the task's own (its terms' weights × integrals over the interval); the
    distance scale is 1 rad for a joint target, 0.1 m for a hand target; e is the target or
    hand-tracking error.

    ``info`` holds every term each step (``cost_<term>``, ``running_cost``, ``distance``,
    ``tracking_error_m``; ``info_level="terms"``, the default) and ``is_success`` at the end of
    an episode (``info_level="episode"``: only the latter).
"""

_ARGUMENTS = """
    ## Arguments

    ``gym.make(id, **options)``: an instance option given is fixed, one left out is drawn at
    every reset; the task builder's other options (``duration``, weights, ``exo_joint``,
    ``exo_gain``, ``exo_delay``); and

    | option | default | meaning |
    |---|---|---|
    | ``action_mode`` | ``"continuous"`` | see Action Space |
    | ``action_map`` | ``"linear"`` | ``"linear"`` or ``"sigmoid"``, see Action Space |
    | ``reward`` | ``"task"`` | see Rewards |
    | ``control_dt`` | 0.01 | control interval [s] |
    | ``substep_dt`` | None | RK4 step [s]; None: the model's safe step (1 ms, rigid tendons) |
    | ``terminate_on_success`` | None | end the episode on success (None: not for ``ocp``) |
    | ``discount`` | 0.99 | the agent's γ, for the ``ocp`` reward's shaping |
    | ``shaping_weight`` | 1.0 | the ``ocp`` reward's potential weight w [1/rad or 1/(0.1 m)] |
    | ``terminal_weight`` | 5.0 | the ``ocp`` reward's weight w_T of the final-state error |
    | ``info_level`` | ``"terms"`` | ``"terms"`` or ``"episode"``, see Rewards |
    | ``backend`` | ``"auto"`` | compile backend of the step function |

    At most 10 000 RK4 substeps per control interval and 100 000 control steps per episode;
    the duration must be a whole number of control intervals. ``reset(options=...)`` fixes
    instance options for one episode, refusing unknown keys and values outside the family's
    range.
"""


class ElbowReachEnv(BrachiumEnv):
    __doc__ = """The elbow moves from an initial angle to a target angle and stops there.

    ## Description

    The ``reach`` task of :mod:`brachium.tasks` on Noorani et al. 2025's elbow (biceps and
    triceps; De Groote curves, activation dynamics): from rest with the muscles relaxed, reach
    ``target_deg`` and stay within the band. One step is one control interval (10 ms): RK4
    substeps of the model in one compiled call, the running-cost integrands integrated by the
    same stages.
""" + _ACTIONS + """
    ## Observation Space

    ``Box(-1000, 1000, (7,), float32)`` (9 entries with ``increment``, which adds the two held
    excitations after the activations):

    | index | observation | unit |
    |---|---|---|
    | 0 | elbow angle | rad |
    | 1 | elbow speed / 10 | rad/s |
    | 2–3 | activations (biceps, triceps) | – |
    | 4 | target angle | rad |
    | 5 | angle − target | rad |
    | 6 | time fraction t / T | – |
""" + _REWARDS + """
    ## Starting State

    At rest at ``initial_deg`` with the muscles relaxed; ``initial_deg`` and ``target_deg``
    uniform over the joint range less 5° at each end, unless given.

    ## Episode End

    - Termination: leaving the joint range, a non-finite state, or success (by default):
      ``DWELL_STEPS`` = 10 consecutive steps within ±5° of the target with |ω| < 1.57 rad/s.
    - Truncation: the time limit ``duration`` (1 s, 100 steps; with ``reward="noorani2025"``
      Noorani et al. 2025's 1000 steps, 10 s, unless ``duration`` is given).
""" + _ARGUMENTS + """
    Instance options: ``initial_deg``, ``target_deg`` [deg].

    ## Version History

    - v0: initial version.
    """
    env_id = "brachium/ElbowReach-v0"


class ArmReachEnv(BrachiumEnv):
    __doc__ = """The hand of the two-link arm moves from a start point to an end point.

    ## Description

    The ``point-to-point`` task of :mod:`brachium.tasks` on the Table II arm (shoulder and
    elbow, 4 muscles): from rest at ``start``, bring the hand to ``end`` [m, from the shoulder]
    and arrive there at rest.
""" + _ACTIONS + """
    ## Observation Space

    ``Box(-1000, 1000, (15,), float32)`` (19 entries with ``increment``, which adds the four
    held excitations after the activations):

    | index | observation | unit |
    |---|---|---|
    | 0–1 | shoulder and elbow angles | rad |
    | 2–3 | shoulder and elbow speeds / 10 | rad/s |
    | 4–7 | activations | – |
    | 8–9 | hand position / 0.5 | m |
    | 10–11 | end point / 0.5 | m |
    | 12–13 | (hand − end) / 0.1 | m |
    | 14 | time fraction t / T | – |
""" + _REWARDS + """
    ## Starting State

    At rest at ``start`` with the muscles relaxed; ``start`` and ``end`` drawn uniformly in
    joint space, unless given.

    ## Episode End

    - Termination: leaving the joint range, a non-finite state, or success (by default):
      ``DWELL_STEPS`` = 10 consecutive steps with the hand within 1 cm of ``end`` and slower
      than the task's speed tolerance.
    - Truncation: the time limit ``duration`` (1 s, 100 steps).
""" + _ARGUMENTS + """
    Instance options: ``start``, ``end`` [m].

    ## Version History

    - v0: initial version.
    """
    env_id = "brachium/ArmReach-v0"


class ArmCircleEnv(BrachiumEnv):
    __doc__ = """The hand of the two-link arm tracks a circle counter-clockwise.

    ## Description

    The ``circle`` task of :mod:`brachium.tasks` on the Table II arm with Ko et al. 2018's
    curves: one revolution of a circle of radius 0.075 m about (0.30, −0.30) m in 1 s, starting
    at ``phase`` [rad, from the lowest point].
""" + _ACTIONS + """
    ## Observation Space

    ``Box(-1000, 1000, (15,), float32)`` (19 entries with ``increment``):

    | index | observation | unit |
    |---|---|---|
    | 0–1 | shoulder and elbow angles | rad |
    | 2–3 | shoulder and elbow speeds / 10 | rad/s |
    | 4–7 | activations | – |
    | 8–9 | (reference − centre) / radius | m |
    | 10–11 | cos and sin of the reference's phase | – |
    | 12–13 | (hand − reference) / 0.05 | m |
    | 14 | time fraction t / T | – |
""" + _REWARDS + """
    ## Starting State

    On the circle at ``phase``, moving with the reference; ``phase`` uniform in [0, 2π) unless
    given.

    ## Episode End

    - Termination: leaving the joint range or a non-finite state.
    - Truncation: the time limit (one revolution, 1 s, 100 steps). ``is_success``: an RMS hand
      error below 1 cm over the episode.
""" + _ARGUMENTS + """
    Instance option: ``phase`` [rad].

    ## Version History

    - v0: initial version.
    """
    env_id = "brachium/ArmCircle-v0"


#: the environment class of each registered id
ENV_CLASSES: dict[str, type[BrachiumEnv]] = {
    cls.env_id: cls for cls in (ElbowReachEnv, ArmReachEnv, ArmCircleEnv)}


__all__ = ["ENV_CLASSES", "ArmCircleEnv", "ArmReachEnv", "ElbowReachEnv"]
