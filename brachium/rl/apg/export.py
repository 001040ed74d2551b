"""A gradient-trained policy in SB3's layout, so that PPO or SAC can fine-tune it
(``--init-from``).

The MLP of :mod:`brachium.rl.apg.policy` is ``a = tanh(W_L … tanh(W_1 o + b_1) … + b_L)``.
SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` computes the mean action
as ``action_net(mlp_extractor.policy_net(o))``, where ``policy_net`` is a stack of ``Linear`` +
activation layers and ``action_net`` one ``Linear``. With the actor's ``net_arch`` set to the
apg hidden widths followed by the action size, and ``tanh`` activations, every apg layer
(the output ``tanh`` included) is a ``policy_net`` layer, and ``action_net`` is the identity:
the PPO policy's deterministic action equals the apg policy's to float32 rounding (tested).
The critic (``vf`` widths of the PPO hyperparameters) and the log standard deviation start as
PPO starts them.

SAC's actor (:class:`stable_baselines3.sac.policies.Actor`) computes the deterministic action
as ``tanh(mu(latent_pi(o)))``: with the actor's ``net_arch`` the apg hidden widths and
``tanh`` activations, the apg hidden layers are ``latent_pi``'s, its last layer is ``mu`` and
SAC's squashing ``tanh`` is the apg output ``tanh``: the deterministic action equals the apg
policy's to float32 rounding (tested). The ``log_std`` layer starts with zero weights and the
bias ``log_std_init`` of the policy's keyword arguments (SB3 uses that value for gSDE only;
its default −3), i.e. the same noise in every state; the critics (``qf`` widths; the
activation is shared with the actor, so tanh) start as SAC starts them.

Observations: the apg policy acts on the environment's raw observations, so a PPO run
initialised from it does not normalise observations (``VecNormalize(norm_obs=False)``;
rewards may still be normalised).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from brachium.errors import ParameterError
from brachium.rl.apg.policy import Architecture

#: the algorithms that can start from an apg policy
FINE_TUNERS = ("ppo", "sac")


def apg_parameters(run_dir: str | Path) -> tuple[Architecture, np.ndarray, dict[str, Any]]:
    """The architecture, parameters and ``config.json`` of the finished apg run ``run_dir``
    (RunNotFoundError if it holds none; ParameterError if it is not an apg run)."""
    from brachium.rl.apg.training import ALGO
    from brachium.rl.evaluation import is_apg_run, load_apg_policy

    if not is_apg_run(run_dir):
        raise ParameterError(f"--init-from {run_dir}: not a run of --algo {ALGO} "
                             "(its config.json names another algorithm, or there is none)")
    policy = load_apg_policy(run_dir)
    arch = policy.model.arch
    for present, what, fix in (
            (arch.residual, "is residual (policy_output=residual: u = a + max(d, 0)(1 - a) + "
             "min(d, 0) a, a the observed activation): it has no path from the observation "
             "to the action besides the MLP", "with policy_output=action"),
            (arch.ramp is not None, "has a ramp-in (start_ramp_s: its excitation blended "
             "with the observed activation at the start)", "without it"),
            (arch.rate is not None, "outputs the excitation's rate (policy_output=rate: the "
             "change of its logit from the previous excitation)", "with policy_output=action")):
        if present:
            raise ParameterError(
                f"--init-from {run_dir}: the apg policy {what}, which SB3's actor "
                f"(action_net(policy_net(obs)), Linear and tanh layers) cannot represent; "
                f"start from an apg run {fix}")
    return policy.model.arch, policy.model.theta, dict(policy.config)


def actor_arch(arch: Architecture, policy_kwargs: Mapping[str, Any] | None,
               algo: str = "ppo") -> dict[str, Any]:
    """The ``policy_kwargs`` of ``algo`` (ppo, sac) for an actor that holds ``arch``:
    ``net_arch`` ``pi`` the apg hidden widths (PPO: then the action size), the critic's
    (PPO ``vf``, SAC ``qf``) the run's own widths (a list ``net_arch`` or its critic entry),
    ``tanh`` activations. ParameterError if ``policy_kwargs`` names another activation or
    another actor."""
    if algo not in FINE_TUNERS:
        raise ParameterError(f"--init-from: only {', '.join(FINE_TUNERS)} can start from an "
                             f"apg policy, not {algo!r}")
    kwargs = dict(policy_kwargs or {})
    net = kwargs.get("net_arch", [64, 64])
    critic = "vf" if algo == "ppo" else "qf"
    vf = list(net.get(critic, [64, 64])) if isinstance(net, Mapping) else list(net)
    pi = [*arch.hidden, arch.n_act] if algo == "ppo" else list(arch.hidden)
    if isinstance(net, Mapping) and "pi" in net and list(net["pi"]) != pi:
        raise ParameterError(f"--init-from: the hyperparameters give the actor net_arch pi="
                             f"{list(net['pi'])}, the apg policy has {pi}; leave pi out")
    if kwargs.get("activation_fn") not in (None, "tanh", "Tanh"):
        raise ParameterError(f"--init-from: the apg policy uses tanh activations, the "
                             f"hyperparameters give activation_fn={kwargs['activation_fn']!r}")
    kwargs.pop("activation_fn", None)  # PPO's default is tanh
    if algo == "sac":  # SAC's is ReLU
        kwargs["activation_fn"] = "tanh"
    kwargs["net_arch"] = {"pi": pi, critic: vf}
    return kwargs


def load_into(model: Any, arch: Architecture, theta: np.ndarray) -> None:
    """Copy the apg parameters ``theta`` into ``model.policy``, built with
    :func:`actor_arch`: a PPO ActorCriticPolicy's ``policy_net`` layers, ``action_net`` set to
    the identity; a SAC actor's ``latent_pi`` layers and ``mu`` (``log_std``: zero weights,
    the bias ``log_std_init``). ParameterError if the policy's shapes are not ``arch``'s."""
    import torch as th

    policy = model.policy
    if hasattr(policy, "actor"):  # SAC
        actor = policy.actor
        linears = [m for m in actor.latent_pi if isinstance(m, th.nn.Linear)] + [actor.mu]
    else:
        linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
    layers = arch.slices()
    if len(linears) != len(layers) or policy.observation_space.shape != (arch.n_obs,):
        raise ParameterError(f"--init-from: the apg policy ({arch.n_obs} observations, "
                             f"layers {arch.sizes}) does not fit this environment's policy "
                             f"({policy.observation_space.shape} observations, "
                             f"{len(linears)} actor layers)")
    with th.no_grad():
        for linear, (w, b, n_out, n_in) in zip(linears, layers, strict=True):
            weight = theta[w].reshape((n_out, n_in), order="F")
            linear.weight.copy_(th.as_tensor(weight, dtype=linear.weight.dtype))
            linear.bias.copy_(th.as_tensor(theta[b], dtype=linear.bias.dtype))
        if hasattr(policy, "actor"):
            policy.actor.log_std.weight.zero_()
            policy.actor.log_std.bias.fill_(float(policy.actor.log_std_init))
        else:
            policy.action_net.weight.copy_(th.eye(arch.n_act,
                                                  dtype=policy.action_net.weight.dtype))
            policy.action_net.bias.zero_()


__all__ = ["FINE_TUNERS", "actor_arch", "apg_parameters", "load_into"]
