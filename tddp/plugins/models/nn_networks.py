"""The networks of the ``nn`` model in JAX: initialisation, prediction, training, rescaling.

An ensemble of E members, each a *mean network* f_e and a *log-variance network* g_e
over scaled inputs ξ (D_in,) and scaled outputs η (D_out,). Parameters are plain pytrees
``{"mean": [(W, b), ...], "log_variance": [(W, b), ...]}`` with a leading member axis E
on every leaf (W: (E, fan_in, fan_out), b: (E, fan_out)), so one ``vmap`` runs the
ensemble. Everything runs in float64 (``jax.enable_x64``): Jacobians are checked against
central differences, which float32 cannot resolve.

This module imports JAX; ``tddp.plugins.models.nn`` imports it only when a model is
built, so ``import tddp`` works without the ``nn`` extra.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

#: Soft bounds of the predicted log-variance, in scaled output units (as PETS bounds it):
#: keeps exp(g) finite early in training and where the data say nothing.
LOG_VARIANCE_LOW, LOG_VARIANCE_HIGH = -20.0, 2.0

#: Where compiled XLA programs are kept between processes (JAX's persistent cache), unless
#: the user configured JAX's cache already or set TDDP_JAX_CACHE to an empty string.
CACHE_DIR = os.environ.get(
    "TDDP_JAX_CACHE",
    str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "tddp" / "jax"),
)


def _persistent_cache() -> None:
    """Keep compiled programs on disk: each learning process otherwise compiles its
    networks' training and prediction programs anew (tens of seconds for a task)."""
    if not CACHE_DIR or jax.config.jax_compilation_cache_dir is not None:
        return
    try:
        Path(CACHE_DIR).mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: compile in every process, as without the cache
        return
    if os.access(CACHE_DIR, os.W_OK):
        jax.config.update("jax_compilation_cache_dir", CACHE_DIR)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


_persistent_cache()

_ACTIVATIONS = {"relu": jax.nn.relu, "tanh": jnp.tanh, "silu": jax.nn.silu}


def init_params(
    rng: np.random.Generator, members: int, input_dim: int, output_dim: int, hidden: tuple
) -> dict:
    """Fresh parameters (numpy, float64): He-scaled normal weights, zero biases."""
    sizes = (input_dim, *hidden, output_dim)

    def network() -> list:
        layers = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            weight = rng.standard_normal((members, fan_in, fan_out)) * np.sqrt(2.0 / fan_in)
            layers.append((weight, np.zeros((members, fan_out))))
        return layers

    params = {"mean": network(), "log_variance": network()}
    # Start the variance network at a small, flat variance (1 % of the scaled range)
    # instead of exp(0) = 1, so the first predictions are not wildly uncertain.
    last_w, last_b = params["log_variance"][-1]
    params["log_variance"][-1] = (0.1 * last_w, last_b + np.log(1e-2))
    return params


def _network(layers: list, xi: jnp.ndarray, activation: str) -> jnp.ndarray:
    act = _ACTIVATIONS[activation]
    h = xi
    for weight, bias in layers[:-1]:
        h = act(h @ weight + bias)
    weight, bias = layers[-1]
    return h @ weight + bias


def _bounded(z: jnp.ndarray) -> jnp.ndarray:
    z = LOG_VARIANCE_HIGH - jax.nn.softplus(LOG_VARIANCE_HIGH - z)
    return LOG_VARIANCE_LOW + jax.nn.softplus(z - LOG_VARIANCE_LOW)


def member_mean(member: dict, xi: jnp.ndarray, activation: str) -> jnp.ndarray:
    """f_e(ξ): (D_in,) or (B, D_in) -> (D_out,) or (B, D_out), scaled units."""
    return _network(member["mean"], xi, activation)


def member_log_variance(member: dict, xi: jnp.ndarray, activation: str) -> jnp.ndarray:
    """g_e(ξ), soft-bounded to [LOG_VARIANCE_LOW, LOG_VARIANCE_HIGH], scaled units."""
    return _bounded(_network(member["log_variance"], xi, activation))


@cache
def predictor(activation: str):
    """jit: (params, ξ (B, D_in)) -> f (E, B, D_out), g (E, B, D_out), ∂f/∂ξ (E, B, D_out, D_in)."""

    def one(member, xi):
        return (
            member_mean(member, xi, activation),
            member_log_variance(member, xi, activation),
            jax.jacfwd(member_mean, argnums=1)(member, xi, activation),
        )

    per_query = jax.vmap(one, in_axes=(None, 0))

    def ensemble(params, xi):
        # A loop over the members (E is static under jit) compiles to plain matrix
        # products, about 30 % faster on CPU than a vmap's batched ones.
        members = params["mean"][0][0].shape[0]
        outs = [per_query(jax.tree_util.tree_map(lambda a, e=e: a[e], params), xi)
                for e in range(members)]  # fmt: skip
        return tuple(jnp.stack(parts) for parts in zip(*outs, strict=True))

    return jax.jit(ensemble)


def optimizer(learning_rate: float, weight_decay: float) -> optax.GradientTransformation:
    """Adam with decoupled weight decay on every parameter."""
    return optax.adamw(learning_rate, weight_decay=weight_decay)


@cache
def trainer(activation: str, variance_loss: str, learning_rate: float, weight_decay: float):
    """jit: (params, opt_state, ξ (S, E, b, D_in), η (S, E, b, D_out)) -> params, opt_state,
    losses (S, E, 2), running S Adam steps per member with lax.scan.

    The mean network minimises the squared error; the log-variance network is fitted to
    the squared errors of the mean network (held fixed in that loss, as the authors train
    their error model on the mean model's errors): ``squared`` regresses exp(g) on e²,
    ``nll`` minimises the Gaussian negative log-likelihood g + e² exp(−g).
    """
    opt = optimizer(learning_rate, weight_decay)

    def loss(member, xi, eta):
        mean = member_mean(member, xi, activation)
        mean_loss = jnp.mean(jnp.square(mean - eta))
        error_sq = jax.lax.stop_gradient(jnp.square(mean - eta))
        log_var = member_log_variance(member, xi, activation)
        if variance_loss == "squared":
            var_loss = jnp.mean(jnp.square(jnp.exp(log_var) - error_sq))
        else:
            var_loss = jnp.mean(log_var + error_sq * jnp.exp(-log_var))
        return mean_loss + var_loss, jnp.stack([mean_loss, var_loss])

    def step(carry, batch):
        member, state = carry
        xi, eta = batch
        grads, parts = jax.grad(loss, has_aux=True)(member, xi, eta)
        updates, state = opt.update(grads, state, member)
        return (optax.apply_updates(member, updates), state), parts

    def member_round(member, state, xi, eta):
        (member, state), parts = jax.lax.scan(step, (member, state), (xi, eta))
        return member, state, parts

    # xi arrives as (S, E, b, D): members on axis 1 of the data, axis 0 of the params.
    ensemble = jax.vmap(member_round, in_axes=(0, 0, 1, 1), out_axes=(0, 0, 1))
    return jax.jit(ensemble)


def init_opt_state(params: dict, learning_rate: float, weight_decay: float):
    """The optimiser's state for every member (leading axis E)."""
    return jax.vmap(optimizer(learning_rate, weight_decay).init)(params)


def rescaled(params: dict, old: tuple, new: tuple) -> dict:
    """Parameters re-expressed for new scalings: the same mean in raw units (exactly) and
    the same variance (up to the soft bounds of the log-variance).

    ``old``/``new`` are (input centre, input scale, output centre, output scale), each
    (D,). With ξ = (x − c)/s, the first layers absorb the input change and the last
    layers the output change (η = (y − c_y)/s_y; log-variances shift by 2 log(s_y/s_y')).
    """
    c_in, s_in, c_out, s_out = (np.asarray(a, float) for a in old)
    n_in, m_in, n_out, m_out = (np.asarray(a, float) for a in new)
    ratio_in = m_in / s_in  # ξ_old = (n_in − c_in)/s_in + ratio_in · ξ_new
    shift_in = (n_in - c_in) / s_in
    ratio_out = s_out / m_out  # η_new = ratio_out · η_old + (c_out − n_out)/m_out
    out = {}
    for name, layers in params.items():
        layers = [(np.asarray(w), np.asarray(b)) for w, b in layers]
        w, b = layers[0]
        layers[0] = (w * ratio_in[None, :, None], b + np.einsum("d,edh->eh", shift_in, w))
        w, b = layers[-1]
        if name == "mean":
            layers[-1] = (w * ratio_out, b * ratio_out + (c_out - n_out) / m_out)
        else:
            layers[-1] = (w, b + 2.0 * np.log(ratio_out))
        out[name] = layers
    return out


def all_finite(tree) -> bool:
    """Whether every leaf of ``tree`` is finite."""
    return all(np.isfinite(np.asarray(leaf)).all() for leaf in jax.tree_util.tree_leaves(tree))
