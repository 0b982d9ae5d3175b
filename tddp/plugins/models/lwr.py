"""``lwr``: locally weighted regression with the expectation improvement (Sec. III).

For a query x with belief N(x̄, Σ) the model weighs every stored sample k by a Gaussian
kernel of width c_k, fits a local linear model (Eq. 15, 16) and returns

- the mean  β̃ᵀ[x̄; 1]                         (Eq. 18),
- the Jacobian β (the weights' dependence on x ignored, as the paper does),
- the covariance J Σ Jᵀ + Q(x̄)                  (Eq. 19), Q the weighted error (Eq. 17).

With ``expectation: true`` the kernel's covariance is diag(c_k²) + diag(Σ) (Sec. III-B),
so the fit smooths over the query's own uncertainty; ``false`` is the paper's NoLWRex.

Inputs are scaled per dimension before distances are taken (the states mix units):
by the stages' bounds where given, else by the data's range, floored at ``scale_floor``
times the declared span or the other dimensions' median span so that an almost-constant
input stays almost constant. Kernel widths are
c_k = clip(c_gain · d_nn(k), c_min, c_max) in those scaled units, d_nn(k) being the
distance to the nearest other sample. The model's derived state (scale, widths, caches)
is a function of the stored samples alone, so M samples given at once give the same model
as M single updates in the same order. In large memories, samples whose weight is below
``prune_threshold`` times the query's largest are dropped; the others are found with KD
trees (one per band of kernel widths) or, where the trees' balls would hold many of them,
with one compiled pass over all samples (see ``lwr_search``). The kernels' exponents and
the local fit run as compiled loops (``lwr_kernels``, ``lwr_fit``).

The module is the model class alone: its option table (``Config``, a quarter of the
lines, each option with its description), the derived state and ``predict``; the
numerics live in ``lwr_fit``, ``lwr_kernels``, ``lwr_numerics`` and ``lwr_search``; the
samples in a ``SampleStore`` (``sample_store``), dims, update prologue and files in
``learned.LearnedModel``.

With ``robust: bisquare`` each sample's kernel weight is multiplied by a robustness
weight from its leave-one-out residual (``lwr_robust``), weighing is exact at every M,
and the down-weighted samples' rate and size are added to the output covariance.

Size: about 480 lines: the option table (each option documented where it is declared)
and the derived state it keeps in step with the samples belong to the one class.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import pydantic
from pydantic import Field

from tddp.core.errors import TddpError
from tddp.core.graph import ProcessContext
from tddp.core.registry import PluginConfig, model
from tddp.plugins.models import learned
from tddp.plugins.models.compiled import announce_compilation
from tddp.plugins.models.lwr_fit import output_belief
from tddp.plugins.models.lwr_kernels import log_weights, sample_rows
from tddp.plugins.models.lwr_numerics import FeatureLayout, update_nearest
from tddp.plugins.models.lwr_robust import RobustWeights, risk_from_sums, row_sums
from tddp.plugins.models.lwr_search import Points, Search
from tddp.plugins.models.sample_store import grow, numeric

FILE_FORMAT = "tddp-lwr"
FILE_VERSION = 1
#: Largest (queries × samples) weight matrix held at once by the exact path.
DENSE_CHUNK_ELEMENTS = 1 << 17


@model("lwr")
class LWRModel(learned.LearnedModel):
    """Locally weighted regression over the samples of one process."""

    exact_jacobian = False
    kind = "lwr"
    file_format = FILE_FORMAT
    file_version = FILE_VERSION

    class Config(PluginConfig):
        c_gain: float = Field(
            0.7,
            gt=0,
            description="Kernel width of a sample = c_gain x its nearest-neighbour "
            "distance (in scaled input units), before clipping to [c_min, c_max].",
        )
        c_min: float = Field(0.01, gt=0, description="Smallest kernel width (scaled units).")
        c_max: float = Field(
            1e6,
            gt=0,
            description="Largest kernel width (scaled units); also the width of "
            "a sample with no neighbour yet.",
        )
        ridge: float = Field(
            1e-4,
            gt=0,
            description="Ridge λ on the local slopes, relative to the kernel "
            "mass and mean width (dimensionless); the bias is not regularised.",
        )
        expectation: bool = Field(
            True,
            description="Expectation improvement (Sec. III-B): widen each kernel by "
            "the query's variances. false = the paper's NoLWRex condition.",
        )
        scaling: Literal["bounds", "data", "none"] = Field(
            "bounds",
            description="Per-dimension input scale: the process's bounds where "
            "given (else the data's range), the data's range, or raw units.",
        )
        scale_floor: float = Field(
            1e-4,
            ge=0,
            lt=1,
            description="Smallest data-range scale of a dimension, as a fraction of its "
            "declared bounds' span, or where it has none of the median span of the other "
            "dimensions: an almost-constant input then stays almost constant instead of "
            "being stretched to count as much as the others. 0 = no floor.",
        )
        min_samples: int = Field(
            3, ge=1, description="Samples needed before the model predicts (`ready`)."
        )
        error_dof: Literal["effective", "paper"] = Field(
            "effective",
            description="Degrees of freedom of Q (Eq. 17): 'paper' uses "
            "tr(W)(1 − D/M); 'effective' its weighted counterpart, unbiased for local fits.",
        )
        prune_threshold: float = Field(
            1e-4,
            gt=0,
            lt=1,
            description="In large memories, drop samples whose weight is "
            "below this fraction of the query's largest weight.",
        )
        tree_min_samples: int = Field(
            5000,
            ge=2,
            description="From this many samples on, weights below prune_threshold "
            "are dropped and the others found by KD trees or one compiled pass; "
            "below it every sample is weighed (exact).",
        )

        robust: Literal["off", "bisquare"] = Field(
            "off",
            description="Robust local fitting: 'bisquare' multiplies each sample's kernel "
            "weight by Tukey's bisquare of its leave-one-out residual over a robust scale "
            "(MAD), so rare gross outliers hardly move the fit; weighing is then exact "
            "at every M. 'off' = the paper's fit.",
        )
        robust_tuning: float = Field(
            4.685, gt=0, description="Bisquare constant t: weight 0 from |e| ≥ t·s on."
        )
        robust_scale_floor: float = Field(
            0.2,
            ge=0,
            description="Smallest robust scale s, as a fraction of the outputs' standard "
            "deviation: noiseless data (MAD ≈ 0) then does not reject the samples at a "
            "genuine discontinuity.",
        )
        robust_iterations: int = Field(
            3, ge=1, le=20, description="Reweighting passes at each refit of the weights."
        )
        robust_start: int = Field(
            20, ge=2, description="Samples before the first refit (all weigh 1 before)."
        )
        robust_growth: float = Field(
            1.25,
            gt=1,
            description="Refit all robustness weights when the samples grow by this factor "
            "since the last refit; samples in between are judged against the last refit.",
        )
        outlier_risk: bool = Field(
            True,
            description="With robust fitting, add the down-weighted samples' local rate × "
            "mean squared residual to the output covariance (their risk stays in the plan).",
        )

        @pydantic.model_validator(mode="after")
        def _widths_ordered(self):
            if self.c_min > self.c_max:
                raise ValueError(f"c_min ({self.c_min}) must not exceed c_max ({self.c_max})")
            return self

    def __init__(self, config: Config | None = None, context: ProcessContext | None = None):
        super().__init__(config if config is not None else self.Config(), context)
        if context is not None:
            self._set_dims(context.input_dim, context.output_dim)
        self._derived = 0  # samples covered by the derived state below
        self._search: Search | None = None  # KD trees of a large memory
        self._screen = False  # whether its ball queries returned many samples
        self._points: Points | None = None
        self._robust: RobustWeights | None = None

    # -- samples -------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        return self.store.count >= self.config.min_samples

    @property
    def kernel_widths(self) -> np.ndarray:
        """c_k (M,) in scaled input units."""
        if self.store.count == 0:
            return np.zeros(0)
        self._refresh()
        return np.sqrt(self._width_sq[: self.store.count])

    @property
    def input_scale(self) -> np.ndarray:
        """Per-dimension input scale (D_in,): ξ = (x − centre) / scale; empty before data."""
        if self.store.count == 0:
            return np.zeros(0)
        self._refresh()
        return self._scale.copy()

    @property
    def robust_weights(self) -> np.ndarray:
        """r_k (M,) of ``robust: bisquare`` (ones when off): see ``lwr_robust``."""
        robust = self._robust_state()
        return np.ones(self.store.count) if robust is None else robust.weights.copy()

    def _robust_state(self) -> RobustWeights | None:
        if self.config.robust == "off" or self.store.count == 0:
            return None
        self._refresh()
        if self._robust is None:
            self._robust = RobustWeights(self)
        self._robust.update(self)
        return self._robust

    def update(self, inputs: np.ndarray, outputs: np.ndarray) -> None:
        """Add samples ``inputs (M, D_in)``, ``outputs (M, D_out)`` (or one sample as 1-D).

        A sample with a NaN or inf is refused with ``TddpError`` and nothing is added.
        """
        batch = self._batch(inputs, outputs)
        if batch is not None:
            self.store.commit(self.store.put(*batch)[1])

    # -- prediction ----------------------------------------------------------------

    def predict(self, mean: np.ndarray, cov: np.ndarray | None = None):
        """Output belief at input beliefs N(mean (B, D_in), cov (B, D_in, D_in)).

        Returns mean (B, D_out), covariance (B, D_out, D_out) and Jacobian β
        (B, D_out, D_in) of the output mean w.r.t. the input mean.
        """
        return self._belief(mean, cov)[:3]

    def outlier_risk(self, mean: np.ndarray, cov: np.ndarray | None = None):
        """(p (B,), P (B, D_out, D_out)) of ``robust: bisquare`` at the input beliefs: the
        local rate of down-weighted samples and P = p · their mean squared residual, the
        term ``outlier_risk: true`` adds to the covariance. Zeros when robust is off."""
        belief = self._belief(mean, cov)
        return belief[3], belief[4]

    def _belief(self, mean, cov):
        if not self.ready:
            raise TddpError(
                f"lwr model{self._where()} has {self.store.count} sample(s) and needs "
                f"{self.config.min_samples} before it can predict; check `model.ready` first "
                "(planners then choose actions at random)"
            )
        announce_compilation("the lwr model")
        dim = self.input_dim
        mean, cov = learned.query_belief(mean, cov, dim, f"lwr predict{self._where()}")
        self._refresh()
        queries = (mean - self._centre) * self._inverse_scale
        if self.config.expectation:
            variance = np.diagonal(cov, axis1=1, axis2=2) * self._inverse_scale_sq
            variance = np.maximum(variance, 0.0)
        else:
            variance = np.zeros_like(queries)
        count = self.store.count
        robust = self._robust_state()
        risk = None
        if count >= self.config.tree_min_samples and robust is None:
            points = self._search_points()
            if self._search is None:
                self._search = Search(points, screen=self._screen)
            sums, sums_sq = self._search.sums(
                points, queries, variance, self.config.prune_threshold
            )
        else:
            sums, sums_sq, risk = self._dense_sums(queries, variance, robust)
        prediction, out_cov, jacobian = output_belief(
            sums,
            sums_sq,
            self._layout,
            queries,
            variance,
            cov,
            self._inverse_scale,
            self.config.ridge,
            count,
            self.config.error_dof,
        )
        rate = np.zeros(len(queries))
        risk_cov = np.zeros_like(out_cov)
        if risk is not None:
            rate, risk_cov = risk_from_sums(risk, self.output_dim)
            if self.config.outlier_risk:
                out_cov += risk_cov
        return prediction + self._output_ref, out_cov, jacobian, rate, risk_cov

    def _dense_sums(self, queries: np.ndarray, variance: np.ndarray, robust=None):
        """W Φ and W² Φ' with every sample weighed, in chunks of queries (bounded memory);
        with ``robust``, W includes r and the sums of its risk rows come third (else None)."""
        count = self.store.count
        features, features_sq = self._features[:count], self._features_sq[:count]
        chunk = max(1, DENSE_CHUNK_ELEMENTS // count)
        sums = np.empty((len(queries), features.shape[1]))
        sums_sq = np.empty((len(queries), features_sq.shape[1]))
        # One weight buffer for every chunk: the same arithmetic on the same shapes as a
        # buffer per chunk, without allocating and first-touching it again each time.
        buffer = np.empty((min(chunk, len(queries)), count))
        risk = None if robust is None else np.empty((len(queries), robust.risk_rows.shape[1]))
        for start in range(0, len(queries), chunk):
            part = slice(start, start + chunk)
            weights = buffer[: len(queries[part])]
            self._dense_weights(queries[part], variance[part], weights)
            if robust is not None:  # sums row by row: the same bits in any batch
                risk[part] = row_sums(weights, robust.risk_rows)
                weights *= robust.weights
                sums[part] = row_sums(weights, features)
                sums_sq[part] = row_sums(np.square(weights, out=weights), features_sq)
                continue
            np.matmul(weights, features, out=sums[part])
            np.matmul(np.square(weights, out=weights), features_sq, out=sums_sq[part])
        return sums, sums_sq, risk

    def _dense_weights(
        self, queries: np.ndarray, variance: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        count = self.store.count
        weights = log_weights(
            queries,
            variance,
            self._xi_t,
            self._width_sq[:count],
            self._inverse_width_sq,
            self._width_range,
            out=out,
        )
        return np.exp(weights, out=weights)

    # -- derived state -------------------------------------------------------------

    def _set_dims(self, input_dim: int, output_dim: int) -> None:
        super()._set_dims(input_dim, output_dim)
        self._layout = FeatureLayout(self.input_dim, self.output_dim)
        # The declared bounds are read whatever the scaling: under `data` they still set
        # the floor of a dimension's scale.
        bounds = np.full((self.input_dim, 2), np.nan)
        if self.context is not None:
            given = np.asarray(self.context.input_bounds, dtype=float).reshape(-1, 2)
            if len(given) == self.input_dim:
                bounds = given
        span = bounds[:, 1] - bounds[:, 0]
        declared = np.isfinite(span) & (span > 0)
        self._declared_span = np.where(declared, span, np.nan)
        self._bounded = declared & (self.config.scaling == "bounds")
        self._bound_centre = np.where(self._bounded, 0.5 * (bounds[:, 0] + bounds[:, 1]), 0.0)
        self._bound_scale = np.where(self._bounded, span, 1.0)

    def _scaling_from(self, low: np.ndarray, high: np.ndarray):
        if self.config.scaling == "none":
            return np.zeros(self.input_dim), np.ones(self.input_dim)
        span = high - low
        floored = np.maximum(np.where(np.isfinite(span), span, 0.0), self._scale_floor(span))
        centre = np.where(self._bounded, self._bound_centre, 0.5 * (low + high))
        scale = np.where(self._bounded, self._bound_scale, np.where(floored > 0, floored, 1.0))
        return centre, scale

    def _scale_floor(self, data_span: np.ndarray) -> np.ndarray:
        """Smallest scale (D_in,) of each dimension scaled by its data range.

        ``scale_floor`` times the dimension's declared span where it has bounds, else times
        the median span (declared, else data) of the other dimensions; 0 where neither
        exists. The median is robust to one large-unit dimension and to a minority of
        almost-constant ones.
        """
        fraction = self.config.scale_floor
        reference = np.where(np.isfinite(self._declared_span), self._declared_span, data_span)
        usable = np.isfinite(reference) & (reference > 0)
        floor = np.zeros(self.input_dim)
        for d in range(self.input_dim):  # D_in is small; one median per dimension
            if np.isfinite(self._declared_span[d]):
                floor[d] = fraction * self._declared_span[d]
                continue
            others = reference[usable & (np.arange(self.input_dim) != d)]
            if len(others):
                floor[d] = fraction * float(np.median(others))
        return floor

    def _refresh(self) -> None:
        """Bring scale, coordinates, widths and features up to the stored samples."""
        count = self.store.count
        if self._derived == count:
            return
        # The first derived quantities and predictions call the compiled kernels: the
        # note comes just before the pause of their compilation, not at the first update.
        announce_compilation("the lwr model")
        old = self._derived
        x = self.store.inputs[:count]
        if old == 0:
            self._low, self._high = x.min(axis=0), x.max(axis=0)
            self._output_ref = self.store.outputs[0].copy()
        else:
            self._low = np.minimum(self._low, x[old:].min(axis=0))
            self._high = np.maximum(self._high, x[old:].max(axis=0))
        centre, scale = self._scaling_from(self._low, self._high)
        if old and not (
            np.array_equal(centre, self._centre) and np.array_equal(scale, self._scale)
        ):
            old = 0  # the scale moved: every coordinate and width is recomputed
        self._centre, self._scale = centre, scale
        self._inverse_scale = 1.0 / scale
        self._inverse_scale_sq = np.square(self._inverse_scale)
        capacity = len(self.store.inputs)
        if old == 0:
            self._xi = np.empty((capacity, self.input_dim))
            self._nearest_sq = np.empty(capacity)
            self._width_sq = np.empty(capacity)
        elif len(self._xi) < capacity:
            self._xi = grow(self._xi, capacity)
            self._nearest_sq = grow(self._nearest_sq, capacity)
            self._width_sq = grow(self._width_sq, capacity)
        self._xi[old:count] = (x[old:] - centre) / scale
        xi = self._xi[:count]
        self._nearest_sq[:count] = update_nearest(xi, self._nearest_sq[:old], old)
        cfg = self.config
        widths = np.clip(cfg.c_gain * np.sqrt(self._nearest_sq[:count]), cfg.c_min, cfg.c_max)
        self._width_sq[:count] = np.square(widths)
        if count < cfg.tree_min_samples or cfg.robust != "off":  # the exact path's rows
            if old == 0:
                self._features = np.empty((capacity, self._layout.size))
                self._features_sq = np.empty((capacity, self._layout.size_squared))
            elif len(self._features) < capacity:
                self._features = grow(self._features, capacity)
                self._features_sq = grow(self._features_sq, capacity)
            outputs = self.store.outputs[old:count] - self._output_ref
            self._features[old:count] = self._layout.features(
                xi[old:], self._width_sq[old:count], outputs
            )
            self._features_sq[old:count] = self._layout.features_squared(xi[old:])
            self._features[:old, self._layout.width] = self._width_sq[:old]
        else:  # the pruned path forms features on the fly; samples only ever grow
            self._features = self._features_sq = None
        self._xi_t = np.ascontiguousarray(xi.T)
        self._inverse_width_sq = 1.0 / self._width_sq[:count]
        live = self._width_sq[:count]
        self._width_range = np.array([live.min(), live.max()])
        self._derived = count
        self._points = None
        if self._search is not None and (old == 0 or not self._search.extend(old, count)):
            self._screen = self._search.screen
            self._search = None

    def _search_points(self) -> Points:
        count = self.store.count
        if self._points is None:
            outputs = self.store.outputs[:count] - self._output_ref
            width_sq = self._width_sq[:count]
            self._points = Points(self._xi[:count], self._xi_t, width_sq,
                                  self._inverse_width_sq, outputs, self._width_range,
                                  sample_rows(self._xi[:count], outputs, width_sq))  # fmt: skip
        return self._points

    # -- files ---------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the samples, config and context to ``path`` (npz; no pickled objects)."""
        inputs, outputs = self.samples
        learned.write(path, self._file_meta(), {"inputs": inputs, "outputs": outputs})

    @classmethod
    def _from_file(cls, meta: dict, arrays: dict) -> LWRModel:
        config = cls.Config.model_validate(meta["config"])
        model_ = cls(config, learned.context_from_json(meta.get("context")))
        model_._dims_from_file(meta)
        inputs, outputs = arrays["inputs"], arrays["outputs"]
        numeric(inputs, outputs)
        if len(inputs):
            model_.update(inputs, outputs)  # the samples checked as any update's
        return model_
