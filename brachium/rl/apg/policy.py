"""The deterministic MLP policy of the analytic-policy-gradient learner, in numpy and CasADi.

One flat parameter vector θ holds every layer: for layer ``l`` with ``n_in`` inputs and
``n_out`` outputs, the weight matrix W (n_out × n_in, **column-major**, CasADi's order) then
the bias b (n_out). Hidden layers apply ``tanh``; the output layer too, so that the action
lies in (−1, 1), the ``continuous`` action space of the environments (excitation
u = (a + 1) / 2). :func:`forward_numpy` and :func:`forward_casadi` evaluate the same formula,
so the policy trained through the CasADi graph (:mod:`brachium.rl.apg.graph`) acts identically
in the environments (:class:`MLPPolicy`).

A **residual** policy (``Architecture.residual``: the observation entries holding each
muscle's current activation) reads the last tanh layer as a bounded change δ ∈ (−1, 1) of the
excitation from the current activation a (:func:`residual_excitation`): u = a + δ (1 − a) for
δ ≥ 0, u = a + δ a for δ < 0, so u ∈ [0, 1] without a clip, δ = 0 holds the activation
exactly (u = a: the activation dynamics are at rest), and raising a muscle that is off keeps
a gradient of order one (the flat end of the tanh is not where the muscle's hold sits).

A **rate** policy (``Architecture.rate``, :class:`RateOutput`) reads it as the change of each
excitation's logit from the previous step's excitation u⁻ (observed: the environments'
``observe_excitation``): logit(u) = logit(r) + s δ, r = max(u⁻, floor) (at the episode's first
step, t = 0, where no excitation is held yet, the observed activation instead, which the
start's holding excitation equals), so u = r / (r + (1 − r) e^(−s δ)) (:func:`rate_excitation`).
The excitation then moves by at most a factor e^s of its odds per control step, from where it
is: δ = 0 holds the previous excitation (and, from the start states, which hold the posture,
the start's activations exactly), and a move of several steps is a ramp instead of a jump.

A **ramp-in** (``Architecture.ramp``, :class:`RampIn`) blends the plain output's excitation
π with each muscle's observed activation a at the start of the episode:
u = a + (1 − e^(−t/τ)) (π − a) (:func:`ramp_excitation`), so that u = a at t = 0 (the start
states hold the posture: the policy starts at rest whatever π) and the excitation can leave
the holding activation only at the pace of τ; after a few τ it is the plain policy. With a
**learnt pace** (``RampIn.spread`` > 0) each muscle's time constant is a function of the
observation, ln τ_i = ln τ + s tanh(c_i + v_i · o) (:func:`ramp_time_constants`), its
n_act × (n_obs + 1) parameters after the MLP's in θ and zero at the start (τ_i = τ): they act
only on the ramp's first few τ, so Adam's per-parameter step size lets the start be learnt at
the full rate however small its share of the gradient.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.rl.imitation import continuous_action


@dataclass(frozen=True)
class RateOutput:
    """Where a rate policy finds its reference excitation, and its limits
    (:func:`rate_excitation`).

    Attributes:
        previous: the observation index of each action's held (previous) excitation.
        start: the observation index of each action's activation (the reference at t = 0).
        time: the observation index of the time fraction t / T.
        step: s, the largest change of the excitation's logit per control step (-).
        floor: the reference excitation is kept in [floor, 1 - floor], so that the logit
            stays finite and a muscle that is off keeps a gradient (-).
    """

    previous: tuple[int, ...]
    start: tuple[int, ...]
    time: int
    step: float = 1.0
    floor: float = 1e-3

    def __post_init__(self) -> None:
        if not 0 < self.step <= 20:
            raise ParameterError(f"rate_step must lie in (0, 20] (the logit's change per "
                                 f"control step), got {self.step}")
        if not 0 < self.floor < 0.5:
            raise ParameterError(f"rate_floor must lie in (0, 0.5), got {self.floor}")
        if len(self.previous) != len(self.start):
            raise ParameterError(f"a rate output needs one previous excitation and one "
                                 f"activation per action, got {self.previous} and "
                                 f"{self.start}")


#: the largest spread s of a learnt ramp pace (ln τ_i within ±s of ln τ)
MAX_RAMP_SPREAD = 5.0


def check_ramp_spread(spread: float) -> float:
    """``spread`` as a float if it lies in [0, :data:`MAX_RAMP_SPREAD`]; ParameterError
    naming ``start_ramp_spread`` otherwise."""
    spread = float(spread)
    if not 0 <= spread <= MAX_RAMP_SPREAD:
        raise ParameterError(f"start_ramp_spread (the largest change of the ramp-in's ln tau "
                             f"a learnt pace makes) must lie in [0, {MAX_RAMP_SPREAD:g}], got "
                             f"{spread}")
    return spread


@dataclass(frozen=True)
class RampIn:
    """Where a ramp-in finds the activations and the time, and its time constant
    (:func:`ramp_excitation`).

    Attributes:
        start: the observation index of each action's activation.
        time: the observation index of the time fraction t / T.
        tau: τ / T, the ramp's time constant as a fraction of the episode (-).
        spread: s, the largest change of ln τ_i a learnt pace may make (0: τ for every muscle
            and observation, no parameters; :func:`ramp_time_constants`) (-).
    """

    start: tuple[int, ...]
    time: int
    tau: float
    spread: float = 0.0

    def __post_init__(self) -> None:
        if not 0 < self.tau <= 10:
            raise ParameterError(f"the ramp-in's time constant must lie in (0, 10] episode "
                                 f"durations, got {self.tau}")
        check_ramp_spread(self.spread)

    @property
    def learnt(self) -> bool:
        """Whether the pace is learnt (spread > 0: parameters of its own in θ)."""
        return self.spread > 0


@dataclass(frozen=True)
class Architecture:
    """The layer sizes of an MLP: ``n_obs`` inputs, ``hidden`` widths, ``n_act`` outputs."""

    n_obs: int
    hidden: tuple[int, ...]
    n_act: int
    #: residual policy: the observation index of each action's current activation (empty:
    #: the output is the action itself)
    residual: tuple[int, ...] = ()
    #: rate policy: where its reference excitation is observed (None: not a rate policy)
    rate: RateOutput | None = None
    #: ramp-in: the start blended with the observed activations (None: none)
    ramp: RampIn | None = None

    def __post_init__(self) -> None:
        if self.ramp is not None and (self.residual or self.rate is not None
                                      or len(self.ramp.start) != self.n_act
                                      or not all(0 <= i < self.n_obs for i in
                                                 (*self.ramp.start, self.ramp.time))):
            raise ParameterError(f"a ramp-in needs the plain output and observation indices "
                                 f"in [0, {self.n_obs}) for each of its {self.n_act} "
                                 f"actions, got {self.ramp}")
        if self.rate is not None:
            idx = (*self.rate.previous, *self.rate.start, self.rate.time)
            if self.residual or len(self.rate.previous) != self.n_act \
                    or not all(0 <= i < self.n_obs for i in idx):
                raise ParameterError(f"a rate policy needs no residual and observation "
                                     f"indices in [0, {self.n_obs}) for each of its "
                                     f"{self.n_act} actions, got {self.rate}")
        if self.residual and (len(self.residual) != self.n_act
                              or not all(0 <= i < self.n_obs for i in self.residual)):
            raise ParameterError(f"a residual policy needs one observation index in [0, "
                                 f"{self.n_obs}) per action ({self.n_act}), got "
                                 f"{self.residual}")

    @property
    def sizes(self) -> tuple[int, ...]:
        """Widths from the input to the output."""
        return (self.n_obs, *self.hidden, self.n_act)

    @property
    def n_mlp(self) -> int:
        """Length of the MLP's part of θ (the whole θ but for a learnt ramp pace)."""
        s = self.sizes
        return sum(s[i] * s[i + 1] + s[i + 1] for i in range(len(s) - 1))

    @property
    def n_params(self) -> int:
        """Length of θ: the MLP's parameters, then a learnt ramp pace's."""
        learnt = self.ramp is not None and self.ramp.learnt
        return self.n_mlp + (self.n_act * (self.n_obs + 1) if learnt else 0)

    def ramp_slices(self) -> tuple[slice, slice] | None:
        """The slices of a learnt ramp pace's V (n_act × n_obs, column-major) and c (n_act)
        in θ; None without one."""
        if self.ramp is None or not self.ramp.learnt:
            return None
        k, n = self.n_mlp, self.n_act * self.n_obs
        return slice(k, k + n), slice(k + n, k + n + self.n_act)

    def slices(self) -> list[tuple[slice, slice, int, int]]:
        """Per layer: the slices of W and b in θ, and (n_out, n_in)."""
        out, k, s = [], 0, self.sizes
        for i in range(len(s) - 1):
            n_in, n_out = s[i], s[i + 1]
            w = slice(k, k + n_in * n_out)
            k += n_in * n_out
            b = slice(k, k + n_out)
            k += n_out
            out.append((w, b, n_out, n_in))
        return out


def initial_parameters(arch: Architecture, rng: np.random.Generator,
                       initial_excitation: float = 0.05, action_map: str = "linear"
                       ) -> np.ndarray:
    """θ at the start: hidden weights orthogonal with gain √2 and biases 0 (SB3's MLP
    initialisation, after Saxe et al. 2014); the output layer's weights orthogonal with gain
    0.01 and its bias such that the initial action gives the excitation
    ``initial_excitation`` (a = 2u − 1 under the ``linear`` action map, a = 0.5 + ln(u /
    (1 − u)) / 5 under ``sigmoid``; bias = artanh(a)) in every muscle, whatever the
    observation (the "fixed excitation" the tests beat)."""
    if not 0 < initial_excitation < 1:
        raise ParameterError(f"initial_excitation must lie in (0, 1), got {initial_excitation}")
    theta = np.zeros(arch.n_params)
    layers = arch.slices()
    for i, (w, b, n_out, n_in) in enumerate(layers):
        gain = 0.01 if i == len(layers) - 1 else math.sqrt(2.0)
        a = rng.standard_normal((max(n_out, n_in), min(n_out, n_in)))
        q, r = np.linalg.qr(a)
        q = q * np.sign(np.diag(r))
        mat = q if n_out >= n_in else q.T
        theta[w] = (gain * mat[:n_out, :n_in]).reshape(-1, order="F")
        if i == len(layers) - 1:
            u = initial_excitation
            act = float(continuous_action(np.array(u), action_map))  # clipped to ±1: refused
            if not -1 < act < 1:
                raise ParameterError(f"initial_excitation {u} lies outside the excitations "
                                     f"of action_map={action_map!r}")
            theta[b] = math.atanh(act)
    return theta


def residual_excitation(delta: Any, a: Any, fmax: Callable[[Any, Any], Any] = np.maximum,
                        fmin: Callable[[Any, Any], Any] = np.minimum) -> Any:
    """The excitation u of a residual policy's output δ ∈ (−1, 1) from the current activation
    a ∈ [0, 1]: u = a + max(δ, 0) (1 − a) + min(δ, 0) a (δ the fraction of the way to full
    excitation, or to zero); ``fmax``/``fmin`` numpy's or CasADi's, so that both evaluate
    this one formula."""
    return a + fmax(delta, 0.0) * (1.0 - a) + fmin(delta, 0.0) * a


def rate_excitation(delta: Any, previous: Any, start: Any, tau: Any, step: float,
                    floor: float, where: Callable[[Any, Any, Any], Any] = np.where,
                    fmax: Callable[[Any, Any], Any] = np.maximum,
                    fmin: Callable[[Any, Any], Any] = np.minimum,
                    exp: Callable[[Any], Any] = np.exp) -> Any:
    """The excitation u of a rate policy's output δ ∈ (−1, 1): logit(u) = logit(r) + s δ with
    the reference r the previous excitation (``previous``) or, at t = 0 (``tau``, the time
    fraction, is 0: the environments hold no excitation yet), the activation (``start``),
    kept in [floor, 1 − floor]; u = r / (r + (1 − r) e^(−s δ)). ``where``, ``fmax``,
    ``fmin``, ``exp`` numpy's or CasADi's, so that both evaluate this one formula."""
    r = where(tau > 0, previous, start)
    r = fmin(fmax(r, floor), 1.0 - floor)
    return r / (r + (1.0 - r) * exp(-step * delta))


def ramp_excitation(pi: Any, a: Any, tau_frac: Any, tau: Any,
                    exp: Callable[[Any], Any] = np.exp) -> Any:
    """The excitation of a ramp-in: u = a + (1 − e^(−t/τ)) (π − a), π the plain output's
    excitation, a the observed activation, ``tau_frac`` the observed time fraction t / T and
    ``tau`` τ / T (one, or one per muscle: :func:`ramp_time_constants`); ``exp`` numpy's or
    CasADi's."""
    return a + (1.0 - exp(-tau_frac / tau)) * (pi - a)


def ramp_time_constants(tau: float, spread: float, z: Any,
                        exp: Callable[[Any], Any] = np.exp,
                        tanh: Callable[[Any], Any] = np.tanh) -> Any:
    """A learnt ramp pace's time constants τ_i = τ e^(s tanh z_i) (as fractions of the
    episode), z_i = c_i + v_i · o the pace's linear function of the observation o: τ at
    z = 0, within a factor e^s of it everywhere."""
    return tau * exp(spread * tanh(z))


def zero_residual(arch: Architecture, theta: np.ndarray) -> np.ndarray:
    """``theta`` with the last layer's weights and biases set to zero: a residual policy that
    holds every activation exactly, a rate policy that holds its reference excitation (δ = 0
    whatever the observation)."""
    w, b, _, _ = arch.slices()[-1]
    theta = np.array(theta, dtype=float)
    theta[w], theta[b] = 0.0, 0.0
    return theta


def forward_numpy(arch: Architecture, theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Actions (n, n_act) in [−1, 1] for observations (n, n_obs) (float64): the last tanh
    layer itself, or for a residual policy the ``linear`` map's action 2u − 1 of
    :func:`residual_excitation`."""
    obs = np.asarray(obs, dtype=float)
    h = obs
    layers = arch.slices()
    for w, b, n_out, n_in in layers:
        W = theta[w].reshape((n_out, n_in), order="F")
        h = np.tanh(h @ W.T + theta[b])
    rs = arch.ramp_slices()
    z = None if rs is None else \
        obs @ theta[rs[0]].reshape((arch.n_act, arch.n_obs), order="F").T + theta[rs[1]]
    return _output(arch, h, lambda idx: obs[:, list(idx)],
                   (np.where, np.maximum, np.minimum, np.exp, np.tanh), z)


def fit_parameters(arch: Architecture, theta: np.ndarray, obs: np.ndarray,
                   actions: np.ndarray, max_iter: int = 500) -> tuple[np.ndarray, float]:
    """θ fitted to (observation, action) pairs from ``theta``: L-BFGS (scipy) on the mean
    over pairs of |forward(θ, obs) − action|² (action units, (−1, 1)), its gradient by
    back-propagation through the tanh layers (numpy). Returns (θ, the final mean squared
    error)."""
    from scipy.optimize import minimize

    if arch.residual or arch.rate is not None or arch.ramp is not None:
        raise ParameterError("fit_parameters fits the plain MLP's tanh output; a residual "
                             "or rate policy starts from zero_residual instead (a ramp-in: "
                             "fit its plain architecture)")
    obs, actions = np.asarray(obs, dtype=float), np.asarray(actions, dtype=float)
    if obs.shape[0] != actions.shape[0] or obs.shape[1:] != (arch.n_obs,) \
            or actions.shape[1:] != (arch.n_act,) or not len(obs):
        raise ParameterError(f"fit_parameters needs (n, {arch.n_obs}) observations and (n, "
                             f"{arch.n_act}) actions, n > 0; got {obs.shape} and "
                             f"{actions.shape}")
    layers = arch.slices()
    n = len(obs)
    # einsum, not BLAS: these products are small, and a threaded BLAS on a loaded machine
    # spends 20x longer synchronising its threads than computing them
    mul = lambda a, b: np.einsum("ij,jk->ik", a, b)  # noqa: E731

    def loss_and_gradient(th: np.ndarray) -> tuple[float, np.ndarray]:
        hs = [obs]
        for w, b, n_out, n_in in layers:
            hs.append(np.tanh(mul(hs[-1], th[w].reshape((n_out, n_in), order="F").T) + th[b]))
        err = hs[-1] - actions
        grad = np.zeros_like(th)
        delta = 2.0 * err / n * (1.0 - hs[-1] ** 2)  # d loss / d pre-activation
        for i in range(len(layers) - 1, -1, -1):
            w, b, n_out, n_in = layers[i]
            grad[w] = mul(delta.T, hs[i]).reshape(-1, order="F")
            grad[b] = delta.sum(axis=0)
            if i:
                W = th[w].reshape((n_out, n_in), order="F")
                delta = mul(delta, W) * (1.0 - hs[i] ** 2)
        return float(np.sum(err * err) / n), grad

    result = minimize(loss_and_gradient, np.asarray(theta, dtype=float), jac=True,
                      method="L-BFGS-B", options={"maxiter": int(max_iter)})
    return result.x, float(result.fun)


def forward_casadi(arch: Architecture, theta: ca.MX | ca.SX, obs: ca.MX | ca.SX
                   ) -> ca.MX | ca.SX:
    """The action (n_act × 1) of observation ``obs`` (n_obs × 1), symbolic (the formula of
    :func:`forward_numpy`)."""
    h = obs
    for w, b, n_out, n_in in arch.slices():
        W = ca.reshape(theta[w.start:w.stop], n_out, n_in)
        h = ca.tanh(ca.mtimes(W, h) + theta[b.start:b.stop])
    rs = arch.ramp_slices()
    z = None if rs is None else \
        ca.mtimes(ca.reshape(theta[rs[0].start:rs[0].stop], arch.n_act, arch.n_obs), obs) \
        + theta[rs[1].start:rs[1].stop]
    return _output(arch, h, lambda idx: ca.vertcat(*[obs[i] for i in idx]),
                   (ca.if_else, ca.fmax, ca.fmin, ca.exp, ca.tanh), z)


def _output(arch: Architecture, h: Any, pick: Callable[[Sequence[int]], Any],
            ops: tuple[Callable[..., Any], ...], z: Any = None) -> Any:
    """The action from the last tanh layer ``h``: ``h`` itself, or the ``linear`` map's
    action 2u − 1 of the residual, rate or ramp-in excitation u; ``pick(idx)`` the
    observation entries ``idx``, ``ops`` numpy's or CasADi's (where, fmax, fmin, exp, tanh),
    ``z`` a learnt ramp pace's linear function of the observation (None: none), so that
    :func:`forward_numpy` and :func:`forward_casadi` evaluate one formula."""
    where, fmax, fmin, exp, tanh = ops
    if arch.residual:
        return 2.0 * residual_excitation(h, pick(arch.residual), fmax, fmin) - 1.0
    if arch.rate is not None:
        rt = arch.rate
        return 2.0 * rate_excitation(h, pick(rt.previous), pick(rt.start), pick((rt.time,)),
                                     rt.step, rt.floor, where, fmax, fmin, exp) - 1.0
    if arch.ramp is not None:
        rp = arch.ramp
        tau = rp.tau if z is None else ramp_time_constants(rp.tau, rp.spread, z, exp, tanh)
        return 2.0 * ramp_excitation((h + 1.0) / 2.0, pick(rp.start), pick((rp.time,)),
                                     tau, exp) - 1.0
    return h


class MLPPolicy:
    """A trained MLP with SB3's ``predict`` interface (what
    :class:`brachium.rl.evaluation.TrainedPolicy` calls).

    Args:
        arch: the layer sizes.
        theta: the parameters.
    """

    def __init__(self, arch: Architecture, theta: Sequence[float] | np.ndarray) -> None:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (arch.n_params,):
            raise ParameterError(f"the policy has {arch.n_params} parameters, got "
                                 f"{theta.shape}")
        self.arch, self.theta = arch, theta

    def predict(self, obs: np.ndarray, deterministic: bool = True
                ) -> tuple[np.ndarray, None]:
        """``(actions, None)`` for observations (n, n_obs) or (n_obs,): the policy is
        deterministic, ``deterministic`` is accepted for SB3's signature."""
        obs = np.asarray(obs, dtype=float)
        single = obs.ndim == 1
        a = forward_numpy(self.arch, self.theta, obs.reshape(1, -1) if single else obs)
        a = a.astype(np.float32)
        return (a[0] if single else a), None


__all__ = ["MAX_RAMP_SPREAD", "Architecture", "MLPPolicy", "RampIn", "RateOutput",
           "check_ramp_spread", "fit_parameters", "forward_casadi", "forward_numpy",
           "initial_parameters", "ramp_excitation", "ramp_time_constants", "rate_excitation",
           "residual_excitation", "zero_residual"]
