"""``nn``: stochastic neural-network process models (the authors' successor to LWR).

Each ensemble member e has a mean network f_e and a log-variance network g_e (diagonal
error variance), over inputs and outputs scaled per dimension. For an input belief
N(x̄, Σ) the model returns

- the mean      μ = (1/E) Σ_e μ_e(x̄),                       μ_e = c_y + s_y · f_e(ξ),
- the Jacobian  J = ∂μ/∂x̄ = (1/E) Σ_e J_e (exact, by forward-mode differentiation),
- the covariance  (1/E) Σ_e [diag(s_y² exp g_e) + J_e Σ J_eᵀ] + (1/E) Σ_e (μ_e − μ)(μ_e − μ)ᵀ,

i.e. model error + input uncertainty through the Jacobian + ensemble spread: the
covariance of the mixture of the members' linearised Gaussians. With one member the
spread vanishes and this is the authors' model (ICRA 2016).

Training is on-line and warm-started. A *training round* happens when the sample count
n reaches ``min_samples`` and then every ``train_every`` samples; it runs
``steps_per_round`` Adam steps on minibatches of ``batch_size`` drawn from the first n
samples, continuing from the current weights and optimiser state. A round's cost is
therefore bounded by steps_per_round × batch_size × E network passes, whatever the
memory size; an update of k samples runs at most ⌈k / train_every⌉ rounds. Everything a
round draws comes from ``seed`` and n alone, so the model is a function of the sample
sequence: M samples given at once give bit-for-bit the model that M single updates give
(a learning run resumed from its database is identical to an uninterrupted one).

The module is the model class alone — its option table, training schedule, prediction
and files; the JAX networks live in ``nn_networks``, the scaling in ``nn_scaling``, the
samples in a ``SampleStore`` and what lwr shares in ``learned.LearnedModel``.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Literal

import numpy as np
import pydantic
from pydantic import Field

from tddp.core.errors import TddpError
from tddp.core.graph import ProcessContext
from tddp.core.registry import PluginConfig, model
from tddp.plugins.models import learned
from tddp.plugins.models.nn_scaling import Ranges, scaling

FILE_FORMAT = "tddp-nn"
FILE_VERSION = 1
#: Widest hidden layer accepted (a typo of a few digits would otherwise exhaust memory).
MAX_WIDTH = 4096
#: Adam steps per compiled call; longer rounds run as several calls of this many steps.
STEP_CHUNK = 500


def _networks():
    try:
        nn_networks = importlib.import_module("tddp.plugins.models.nn_networks")
    except ImportError as error:  # the optional extra is missing
        raise TddpError(
            f"the nn model needs JAX and optax ({error}); install them with "
            "`pip install 'tddp[nn]'`"
        ) from error
    return nn_networks


def _x64():
    """Float64 within JAX for this model only (JAX's default is float32, process-wide)."""
    import jax

    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(True)
    from jax.experimental import enable_x64  # JAX before 0.6

    return enable_x64(True)


@model("nn")
class NNModel(learned.LearnedModel):
    """Mean and log-variance networks (an ensemble of them) over one process's samples."""

    exact_jacobian = True
    kind = "nn"
    file_format = FILE_FORMAT
    file_version = FILE_VERSION

    class Config(PluginConfig):
        hidden: tuple[int, ...] = Field(
            (64, 64),
            min_length=1,
            max_length=16,
            description="Hidden layer widths of both networks.",
        )
        activation: Literal["silu", "tanh", "relu"] = Field(
            "silu",
            description="Hidden activation. silu and tanh give smooth Jacobians for the "
            "gradient planners; relu is the authors' choice.",
        )
        ensemble: int = Field(
            1, ge=1, le=64, description="Members E; E > 1 adds their spread (epistemic) to cov."
        )
        variance_loss: Literal["squared", "nll"] = Field(
            "squared",
            description="How the log-variance network g fits the mean network's squared "
            "errors e²: 'squared' regresses exp(g) on e² (as the authors), 'nll' minimises "
            "g + e² exp(−g) (the Gaussian likelihood, as PETS).",
        )
        learning_rate: float = Field(1e-3, gt=0, description="Adam step size.")
        weight_decay: float = Field(
            1e-4, ge=0, description="Decoupled weight decay of every parameter."
        )
        batch_size: int = Field(
            32, ge=1, le=1 << 16, description="Samples per Adam step (with replacement)."
        )
        steps_per_round: int = Field(
            100, ge=1, description="Adam steps of one training round (bounds an update's cost)."
        )
        train_every: int = Field(
            1, ge=1, description="Samples between training rounds (1: a round per sample)."
        )
        min_samples: int = Field(
            3, ge=1, description="Samples at the first training round; `ready` from then on."
        )
        scaling: Literal["bounds", "data", "none"] = Field(
            "bounds",
            description="Per-dimension scale of inputs and outputs: the process's bounds "
            "where given (else the data's range), the data's range, or raw units.",
        )
        seed: int = Field(0, ge=0, description="Seed of initial weights and minibatches.")

        @pydantic.field_validator("hidden")
        @classmethod
        def _positive(cls, value: tuple[int, ...]) -> tuple[int, ...]:
            if any(not 1 <= width <= MAX_WIDTH for width in value):
                raise ValueError(f"every hidden width must be in 1..{MAX_WIDTH}, got {list(value)}")
            return value

    def __init__(self, config: Config | None = None, context: ProcessContext | None = None):
        super().__init__(config if config is not None else self.Config(), context)
        self._net = _networks()
        self._rounds = 0
        self._ranges: Ranges | None = None
        self._scaling: tuple[np.ndarray, ...] | None = None
        self._params = None
        self._opt_state = None
        if context is not None:
            self._set_dims(context.input_dim, context.output_dim)

    # -- samples and training ------------------------------------------------------

    @property
    def ready(self) -> bool:
        return self._params is not None

    @property
    def rounds(self) -> int:
        """Training rounds run so far."""
        return self._rounds

    def update(self, inputs: np.ndarray, outputs: np.ndarray) -> None:
        """Add samples ``inputs (M, D_in)``, ``outputs (M, D_out)`` and run the training
        rounds they complete. A sample with a NaN or inf is refused with
        ``TddpError`` and the model is unchanged; so is a round that diverges."""
        batch = self._batch(inputs, outputs)
        if batch is None:
            return
        old, needed = self.store.put(*batch)
        saved = (self._rounds, self._ranges.copy(), self._scaling, self._params, self._opt_state)
        try:
            for n in self._round_points(old, needed):
                self._train_round(n)
        except BaseException:
            self._rounds, self._ranges, self._scaling, self._params, self._opt_state = saved
            raise
        self.store.commit(needed)

    def _round_points(self, old: int, new: int) -> range:
        """Sample counts n in (old, new] at which a training round runs."""
        first, every = self.config.min_samples, self.config.train_every
        if old >= first:
            first += -(-(old + 1 - first) // every) * every
        return range(first, new + 1, every)

    def _train_round(self, n: int) -> None:
        cfg, net = self.config, self._net
        self._ranges.extend(self.store.inputs, self.store.outputs, n)
        new = scaling(self._ranges, self._bounds, cfg.scaling)
        if self._params is None:
            rng = np.random.default_rng(np.random.SeedSequence(cfg.seed))
            self._params = net.init_params(
                rng, cfg.ensemble, self.input_dim, self.output_dim, cfg.hidden
            )
            with _x64():
                self._opt_state = net.init_opt_state(
                    self._params, cfg.learning_rate, cfg.weight_decay
                )
        elif not all(np.array_equal(a, b) for a, b in zip(new, self._scaling, strict=True)):
            self._params = net.rescaled(self._params, self._scaling, new)
        self._scaling = new
        c_in, s_in, c_out, s_out = new
        train = net.trainer(cfg.activation, cfg.variance_loss, cfg.learning_rate, cfg.weight_decay)
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, n]))
        params, state = self._params, self._opt_state
        with _x64():
            for start in range(0, cfg.steps_per_round, STEP_CHUNK):
                steps = min(STEP_CHUNK, cfg.steps_per_round - start)
                rows = rng.integers(0, n, (steps, cfg.ensemble, cfg.batch_size))
                xi = (self.store.inputs[rows] - c_in) / s_in
                eta = (self.store.outputs[rows] - c_out) / s_out
                params, state, _ = train(params, state, xi, eta)
        if not net.all_finite(params):
            raise TddpError(
                f"nn update{self._where()}: training round at {n} samples diverged (non-finite "
                f"weights); the model is unchanged. Lower learning_rate ({cfg.learning_rate})"
            )
        self._params, self._opt_state = params, state
        self._rounds += 1

    # -- prediction ----------------------------------------------------------------

    def predict(self, mean: np.ndarray, cov: np.ndarray | None = None):
        """Output belief at input beliefs N(mean (B, D_in), cov (B, D_in, D_in)).

        Returns mean (B, D_out), covariance (B, D_out, D_out) and Jacobian
        (B, D_out, D_in) of the output mean w.r.t. the input mean, in raw units.
        """
        if not self.ready:
            raise TddpError(
                f"nn model{self._where()} has {self.store.count} sample(s) and trains first at "
                f"{self.config.min_samples}; check `model.ready` first "
                "(planners then choose actions at random)"
            )
        dim = self.input_dim
        mean, cov = learned.query_belief(mean, cov, dim, f"nn predict{self._where()}")
        batch = len(mean)
        c_in, s_in, c_out, s_out = self._scaling
        # Batches are padded to a power of two so that few shapes are ever compiled.
        padded = np.zeros((1 << max(0, batch - 1).bit_length(), dim))
        padded[:batch] = (mean - c_in) / s_in
        with _x64():
            f, g, jf = self._net.predictor(self.config.activation)(self._params, padded)
        f, g, jf = (np.asarray(a)[:, :batch] for a in (f, g, jf))
        means = c_out + s_out * f  # (E, B, D_out)
        jacobians = jf * (s_out[:, None] / s_in[None, :])  # (E, B, D_out, D_in)
        variances = np.square(s_out) * np.exp(g)
        out_mean = means.mean(axis=0)
        jacobian = jacobians.mean(axis=0)
        through = np.einsum("ebij,bjk,eblk->bil", jacobians, cov, jacobians) / len(means)
        spread = means - out_mean
        out_cov = through + np.einsum("ebi,ebj->bij", spread, spread) / len(means)
        diagonal = np.arange(self.output_dim)
        out_cov[:, diagonal, diagonal] += variances.mean(axis=0)
        out_cov = 0.5 * (out_cov + np.swapaxes(out_cov, 1, 2))
        return out_mean, out_cov, jacobian

    # -- scaling and context -------------------------------------------------------

    def _set_dims(self, input_dim: int, output_dim: int) -> None:
        super()._set_dims(input_dim, output_dim)
        bounds = [np.full((self.input_dim, 2), np.nan), np.full((self.output_dim, 2), np.nan)]
        if self.context is not None:
            for i, given in enumerate((self.context.input_bounds, self.context.output_bounds)):
                given = np.asarray(given, dtype=float).reshape(-1, 2)
                if len(given) == len(bounds[i]):
                    bounds[i] = given
        self._bounds = tuple(bounds)
        self._ranges = Ranges(self.input_dim, self.output_dim)

    # -- files ---------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write samples, weights, optimiser state, scaling, config and context to ``path``
        (npz of plain arrays and JSON; nothing pickled). A loaded model continues exactly."""
        import jax

        meta = self._file_meta()
        meta["rounds"] = self._rounds
        meta["ranged"] = None if self._ranges is None else self._ranges.count
        arrays = {}
        arrays["inputs"], arrays["outputs"] = self.samples
        if self._ranges is not None:
            arrays.update(self._ranges.arrays())
        if self._params is not None:
            arrays["scaling"] = np.stack(self._scaling_rows())
            for prefix, tree in (("param", self._params), ("opt", self._opt_state)):
                for i, leaf in enumerate(jax.tree_util.tree_leaves(tree)):
                    arrays[f"{prefix}_{i}"] = np.asarray(leaf)
        learned.write(path, meta, arrays)

    def _scaling_rows(self) -> list[np.ndarray]:
        c_in, s_in, c_out, s_out = self._scaling
        return [np.r_[c_in, c_out], np.r_[s_in, s_out]]

    @classmethod
    def _from_file(cls, meta: dict, arrays: dict) -> NNModel:
        import jax

        model_ = cls(
            cls.Config.model_validate(meta["config"]),
            learned.context_from_json(meta["context"]),
        )
        if meta["input_dim"] is None:
            return model_
        model_._dims_from_file(meta)
        model_.store.load(arrays["inputs"], arrays["outputs"])
        model_._rounds = int(meta["rounds"])
        model_._ranges.restore(arrays, int(meta["ranged"]))
        if "scaling" not in arrays:
            return model_
        centre, scale = arrays["scaling"]
        d = model_.input_dim
        model_._scaling = (centre[:d], scale[:d], centre[d:], scale[d:])
        cfg, net = model_.config, model_._net
        template = net.init_params(
            np.random.default_rng(0), cfg.ensemble, d, model_.output_dim, cfg.hidden
        )
        with _x64():
            opt_template = net.init_opt_state(template, cfg.learning_rate, cfg.weight_decay)
        trees = (("param", template, "_params"), ("opt", opt_template, "_opt_state"))
        for prefix, tree, slot in trees:
            leaves, treedef = jax.tree_util.tree_flatten(tree)
            loaded = []
            for i, leaf in enumerate(leaves):
                stored = arrays[f"{prefix}_{i}"]
                if stored.shape != np.shape(leaf):
                    raise ValueError(
                        f"{prefix}_{i} has shape {stored.shape}, expected {np.shape(leaf)}"
                    )
                loaded.append(stored)
            if f"{prefix}_{len(leaves)}" in arrays:
                raise ValueError(f"more {prefix} arrays than this config's networks hold")
            with _x64():
                restored = [jax.numpy.asarray(a) for a in loaded]
                setattr(model_, slot, jax.tree_util.tree_unflatten(treedef, restored))
        return model_
